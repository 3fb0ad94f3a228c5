"""The baselines that need no images and no ground truth.

`no_action`: keeps the speed it had at the first observation of the run along the route
centre (defines the reference impact speed and the progress denominator).
`constant_velocity`: extrapolates the ego's current speed and yaw rate (a unicycle),
ignoring route and scene.
`stop`: brakes to a standstill at once, straight ahead: a planner that never meets a
threat in time, so the scores must not reward it (it keeps that hole tested).
"""

from __future__ import annotations

import numpy as np

from bridgead.interface import Observation, Plan
from campaigns.planners.common import PLAN_TIMES, ego_pose, world_to_ego
from campaigns.planners.route_frame import RouteFrame


class NoActionPlanner:
    name = "no_action"
    privileged = False
    needs_images = False

    def __init__(self) -> None:
        self._speed: float | None = None

    def reset(self) -> None:
        self._speed = None

    def plan(self, observation: Observation) -> Plan:
        if self._speed is None:
            self._speed = float(observation.ego_state.speed)
        frame = RouteFrame(observation.route)
        pos, _ = ego_pose(observation)
        s0, _ = frame.project(pos)
        world = frame.position(float(s0) + self._speed * PLAN_TIMES, 0.0)   # (T_PLAN, 2)
        return Plan(trajectory=world_to_ego(observation.ego2world, world))


class ConstantVelocityPlanner:
    name = "constant_velocity"
    privileged = False
    needs_images = False

    def reset(self) -> None:
        pass

    def plan(self, observation: Observation) -> Plan:
        v = float(observation.ego_state.speed)
        w = float(observation.ego_state.yaw_rate)
        # Unicycle at constant speed and yaw rate, from the origin of the ego frame.
        if abs(w) < 1e-4:
            x, y = v * PLAN_TIMES, np.zeros_like(PLAN_TIMES)
        else:
            x = v / w * np.sin(w * PLAN_TIMES)
            y = v / w * (1.0 - np.cos(w * PLAN_TIMES))
        return Plan(trajectory=np.stack([x, y], axis=1))


class StopPlanner:
    name = "stop"
    privileged = False
    needs_images = False

    def __init__(self, decel_mps2: float = 6.0) -> None:
        if not decel_mps2 > 0:
            raise ValueError(f"decel_mps2 must be > 0, got {decel_mps2}")
        self.decel_mps2 = decel_mps2

    def reset(self) -> None:
        pass

    def plan(self, observation: Observation) -> Plan:
        v = max(0.0, float(observation.ego_state.speed))
        t = np.minimum(PLAN_TIMES, v / self.decel_mps2)       # s, braking ends at standstill
        x = v * t - 0.5 * self.decel_mps2 * t**2
        return Plan(trajectory=np.stack([x, np.zeros_like(x)], axis=1))
