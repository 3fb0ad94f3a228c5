"""The privileged expert drives like a careful driver: no swerve, no crash where there is no threat.

The curve case (issue 19): an oncoming bus in its own lane in the bend. Its constant-velocity
track is a straight line in the world; read in route coordinates it cut across the ego lane
(l from +3.5 to -12.5 m over 6 s), so the expert saw its own lane blocked and the bus's lane
free, and swerved into the bus.
"""

from __future__ import annotations

import numpy as np
import pytest

from bridgead.interface import PLAN_DT, T_MOT, Command, EgoState, GroundTruth, Observation
from campaigns.jobs import plan_jobs
from campaigns.observation import route_ahead
from campaigns.planners.expert import ExpertPlanner
from campaigns.planners.route_frame import RouteFrame
from campaigns.runner import RunOptions, execute_run
from campaigns.schema import parse_campaign
from worlds.layouts import make_curve, make_straight

BUS = (11.5, 2.6, 3.3)   # worlds.actors: length, width, height

CURVE_ONCOMING_BUS = """\
name: curve-oncoming-bus
seed: 0
runs_per_scenario: 3
duration_s: 8
planner: {name: expert}
controller: {name: mpc}
scenarios:
  - id: curve-oncoming-bus
    type: control
    world: curve
    ego: {speed_mps: 12}
    actors:   # oncoming in its own lane through the bend at 10 m/s
      - {kind: bus, waypoints: [[0, 110, 3.5], [12, -10, 3.5]], jitter: {s_m: 10, l_m: 0.3}}
"""


def _oncoming_observation(route, s_ego: float, s_actor: float, l_actor: float, speed: float,
                          ego_speed: float = 12.0) -> Observation:
    """The ego on the reference line at s_ego; a bus at (s_actor, l_actor) driving against
    the route at `speed`, with a constant-velocity predicted_xy (what the runner fills)."""
    ego_xy = np.asarray(route.position(s_ego, 0.0))
    yaw = route.heading_at(s_ego)
    e2w = np.eye(4)
    e2w[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    e2w[:2, 3] = ego_xy
    rot = e2w[:2, :2]
    xy = np.asarray(route.position(s_actor, l_actor))
    yaw_a = route.heading_at(s_actor) + np.pi
    vel = speed * np.array([np.cos(yaw_a), np.sin(yaw_a)])               # world
    steps = PLAN_DT * np.arange(1, T_MOT + 1)
    pred = ((xy[None] + vel[None] * steps[:, None]) - ego_xy) @ rot      # ego frame (T_MOT, 2)
    centre = (xy - ego_xy) @ rot
    box = [centre[0], centre[1], BUS[2] / 2, *BUS, yaw_a - yaw]
    gt = GroundTruth(boxes=np.array([box]), classes=["bus"], velocities=(vel @ rot)[None],
                     ids=np.array([1]), is_target=np.array([False]), predicted_xy=pred[None])
    ego = EgoState(speed=ego_speed, velocity=np.array([ego_speed, 0.0]), acceleration=np.zeros(2),
                   yaw_rate=0.0, canbus=np.zeros(16))
    return Observation(timestamp=0.0, images={}, calibration={}, ego2world=e2w, ego_state=ego,
                       route=route_ahead(route, s_ego), command=Command.STRAIGHT, ground_truth=gt)


@pytest.mark.parametrize("s_actor", [60.0, 90.0, 120.0])
def test_an_oncoming_vehicle_in_a_bend_keeps_its_lane_in_route_coordinates(s_actor):
    route = make_curve().routes["straight"]   # straight to s = 40 m, then a 100 m left bend
    obs = _oncoming_observation(route, 0.0, s_actor, 3.5, 10.0)
    expert = ExpertPlanner()
    frame = RouteFrame(obs.route)
    tracks = expert._actor_tracks(obs, frame)
    s0 = float(frame.project(np.asarray(route.position(0.0, 0.0)))[0])
    # In its own lane over the whole horizon, at its speed along the road (10 m/s at l = 3.5
    # inside the bend is 10.4 m/s of the reference line's s).
    assert np.abs(tracks["l"][0] - 3.5).max() < 0.1
    ds = np.diff(tracks["s"][0]) / PLAN_DT
    assert np.all((ds > -10.5) & (ds < -9.9)), ds
    assert tracks["s"][0, 0] == pytest.approx(s0 + s_actor, abs=0.2)


def test_road_following_changes_nothing_on_a_straight_road():
    route = make_straight().routes["straight"]
    obs = _oncoming_observation(route, 0.0, 80.0, 3.5, 10.0)
    expert = ExpertPlanner()
    frame = RouteFrame(obs.route)
    tracks = expert._actor_tracks(obs, frame)
    world = obs.ground_truth.predicted_xy[0] @ obs.ego2world[:2, :2].T + obs.ego2world[:2, 3]
    s, l = frame.project(world)
    assert np.allclose(tracks["s"][0, 1:], s, atol=1e-6) and np.allclose(tracks["l"][0, 1:], l, atol=1e-6)


@pytest.mark.parametrize("s_actor", [60.0, 90.0, 120.0])
def test_the_expert_cruises_in_lane_past_an_oncoming_bus_in_a_bend(s_actor):
    route = make_curve().routes["straight"]
    expert = ExpertPlanner()
    expert.plan(_oncoming_observation(route, 0.0, s_actor, 3.5, 10.0))
    assert expert.last_choice["target_l"] == 0.0
    assert expert.last_choice["option"] == 0          # tracks the cruise speed: no braking


def test_closed_loop_curve_with_an_oncoming_bus_no_swerve_no_collision():
    campaign = parse_campaign(CURVE_ONCOMING_BUS, "curve_oncoming_bus.yaml")
    jobs = plan_jobs(campaign)
    assert len(jobs) == 3
    for job in jobs:
        row = execute_run(campaign, job, RunOptions(keep_trajectory=False))
        assert row["status"] == "ok", row["error"]
        assert not row["collided"] and not row["offroad"], job
        assert row["max_lateral_offset_m"] < 0.5, (job, row["max_lateral_offset_m"])   # kept its lane
        assert row["progress"] == pytest.approx(1.0, abs=0.1), (job, row["progress"])  # did not brake
