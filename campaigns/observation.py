"""Building the planner's Observation from a world (DESIGN.md, "Observation -> plan -> control")."""

from __future__ import annotations

import math

import numpy as np

from bridgead.interface import PLAN_DT, T_MOT, Command, EgoState, GroundTruth, Observation

ROUTE_BEHIND_M = 10.0    # the route polyline starts this far behind the ego ...
ROUTE_AHEAD_M = 150.0    # ... and reaches this far ahead (a navigation system's view)
ROUTE_STEP_M = 2.0


def route_ahead(route, s_ego: float) -> np.ndarray:
    """(P, 2) world polyline of the route from s_ego - 10 m to s_ego + 150 m."""
    s = np.arange(s_ego - ROUTE_BEHIND_M, s_ego + ROUTE_AHEAD_M + 1e-9, ROUTE_STEP_M)
    return np.array([route.position(float(si), 0.0) for si in s], dtype=float)


def neuroncap_command(x: float, y: float, yaw: float, speed: float, route) -> Command:
    """NeuroNCAP's rule: the point max(v, 2 m/s) * 3 s straight ahead of the ego, projected
    onto the route and expressed in the ego frame; lateral > 2 m left, < -2 m right."""
    d = max(speed, 2.0) * 3.0
    ahead = np.array([x + d * math.cos(yaw), y + d * math.sin(yaw)])
    s, _ = route.local_coordinates(ahead)
    proj = np.asarray(route.position(s, 0.0), dtype=float)
    rel = proj - np.array([x, y])
    lateral = -math.sin(yaw) * rel[0] + math.cos(yaw) * rel[1]
    if lateral > 2.0:
        return Command.LEFT
    if lateral < -2.0:
        return Command.RIGHT
    return Command.STRAIGHT


def _quat_wxyz(yaw: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def ego_state_of(world) -> EgoState:
    """Speed, ego-frame velocity and acceleration, yaw rate and the nuScenes CAN-bus vector."""
    st = world.ego_state()
    velocity = np.array([st.vx, st.vy], dtype=float)
    acceleration = np.asarray(world.ego_acceleration(), dtype=float)[:2]
    canbus = np.zeros(16)
    canbus[0:3] = (st.x, st.y, 0.0)
    canbus[3:7] = _quat_wxyz(st.yaw)
    canbus[7:9] = acceleration
    canbus[9] = 0.0
    canbus[10:13] = (0.0, 0.0, st.yaw_rate)
    canbus[13:15] = velocity
    canbus[15] = 0.0
    return EgoState(speed=float(math.hypot(st.vx, st.vy)), velocity=velocity, acceleration=acceleration,
                    yaw_rate=float(st.yaw_rate), canbus=canbus)


def predicted_ground_truth(world, ego2world: np.ndarray) -> GroundTruth:
    """Ground truth with predicted_xy: each actor's ground-truth state extrapolated at
    constant velocity over T_MOT steps of 0.5 s, in the ego frame (the scripted future is
    not revealed). The expert adds to it the turns and speed changes it reads from the
    actors' recent states (campaigns/planners/expert.py, ExpertPlanner._manoeuvre)."""
    gt = world.ground_truth()
    states = {a.actor_id: a for a in world.actor_states()}
    steps = PLAN_DT * np.arange(1, T_MOT + 1)                       # (T_MOT,)
    rot = ego2world[:2, :2]
    pred = np.zeros((len(gt.ids), T_MOT, 2))
    for n, actor_id in enumerate(np.asarray(gt.ids).tolist()):
        a = states.get(int(actor_id))
        if a is None:
            pred[n] = gt.boxes[n, :2] + np.asarray(gt.velocities[n])[None] * steps[:, None]
            continue
        xy = np.array([a.x, a.y])[None] + np.array([a.vx, a.vy])[None] * steps[:, None]   # world
        pred[n] = (xy - ego2world[:2, 3]) @ rot
    gt.predicted_xy = pred
    return gt


def build_observation(world, route, privileged: bool, with_images: bool) -> Observation:
    st = world.ego_state()
    ego2world = np.asarray(world.ego2world(), dtype=float)
    s_ego, _ = route.local_coordinates(np.array([st.x, st.y]))
    return Observation(
        timestamp=float(world.time),
        images=world.render() if with_images else {},
        calibration=world.calibration(),
        ego2world=ego2world,
        ego_state=ego_state_of(world),
        route=route_ahead(route, float(s_ego)),
        command=neuroncap_command(st.x, st.y, st.yaw, math.hypot(st.vx, st.vy), route),
        ground_truth=predicted_ground_truth(world, ego2world) if privileged else None,
    )
