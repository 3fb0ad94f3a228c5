"""Pure pursuit (Coulter 1992) with the PID speed loop: the classic geometric baseline.

Steering = atan(2 L_eff sin(alpha) / l_d): the circle through the rear axle tangent to
the heading that reaches the path point one lookahead distance ahead. L_eff =
wheelbase + understeer * v^2 so the identified understeer is compensated.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.config import PurePursuitConfig
from controllers.interface import Actuation, PredictedObstacle, TrackerStepInfo, VehicleState
from controllers.speed_pid import SpeedPID
from controllers.timed_path import TimedPath
from controllers.tracker_base import TrackerBase


def predict_pose(state: VehicleState, steering: float, horizon_s: float, wheelbase: float
                 ) -> tuple[float, float, float]:
    """Kinematic prediction of the rear-axle pose `horizon_s` ahead (latency compensation)."""
    if horizon_s <= 0.0:
        return state.x, state.y, state.yaw
    v = state.vx
    yaw_rate = v * math.tan(steering) / wheelbase
    yaw_mid = state.yaw + 0.5 * yaw_rate * horizon_s
    return (state.x + v * math.cos(yaw_mid) * horizon_s,
            state.y + v * math.sin(yaw_mid) * horizon_s,
            state.yaw + yaw_rate * horizon_s)


class PurePursuit(TrackerBase):
    name = "pure_pursuit"

    def __init__(self, config: PurePursuitConfig) -> None:
        super().__init__(config)
        self.speed_loop = SpeedPID(config.speed, config.dt)

    def _reset(self, state: VehicleState) -> None:
        self.speed_loop.reset()

    def _control(self, state: VehicleState, path: TimedPath,
                 obstacles: list[PredictedObstacle] | None) -> tuple[Actuation, TrackerStepInfo]:
        c, veh = self.config, self.vehicle
        v = max(state.vx, 0.0)
        x, y, yaw = predict_pose(state, state.steering, c.latency_comp_s, veh.wheelbase_m)
        s_car, lateral, _, _ = path.project(np.array([x, y]))
        lookahead = c.lookahead_min_m + c.lookahead_gain_s * v
        target = path.point_at_arclength(s_car + lookahead)
        dx, dy = target[0] - x, target[1] - y
        dist = math.hypot(dx, dy)
        if dist < 0.5:  # the path ends at the car (a stop): keep straight
            steering = 0.0
        else:
            alpha = math.atan2(dy, dx) - yaw
            wheelbase_eff = veh.wheelbase_m + veh.understeer_s2pm * v * v
            steering = math.atan2(2.0 * wheelbase_eff * math.sin(alpha), dist)
        accel = self.speed_loop(state.t, v, path.project(np.array([state.x, state.y]))[0], path)
        info = TrackerStepInfo(predicted_xy=target[None, :], status="ok",
                               extra={"lateral_error_m": lateral, "lookahead_m": lookahead})
        return Actuation(steering, accel), info
