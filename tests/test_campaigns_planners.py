"""Planners and the observation pieces on hand-made observations (no MuJoCo)."""

from __future__ import annotations

import numpy as np
import pytest

from bridgead.interface import Command, EgoState, GroundTruth, Observation
from campaigns.observation import neuroncap_command, route_ahead
from campaigns.planners import build_planner, needs_images
from campaigns.planners.route_frame import RouteFrame
from worlds.layouts import make_junction, make_straight


def _obs(x=0.0, y=0.0, yaw=0.0, speed=10.0, boxes=(), route=None) -> Observation:
    e2w = np.eye(4)
    e2w[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    e2w[:2, 3] = (x, y)
    route = make_straight().routes["straight"] if route is None else route
    s0, _ = route.local_coordinates(np.array([x, y]))
    boxes = np.array(boxes, dtype=float).reshape(-1, 7)
    gt = GroundTruth(boxes=boxes, classes=["car"] * len(boxes), velocities=np.zeros((len(boxes), 2)),
                     ids=np.arange(1, len(boxes) + 1), is_target=np.ones(len(boxes), bool))
    ego = EgoState(speed=speed, velocity=np.array([speed, 0.0]), acceleration=np.zeros(2), yaw_rate=0.0,
                   canbus=np.zeros(16))
    return Observation(timestamp=0.0, images={}, calibration={}, ego2world=e2w, ego_state=ego,
                       route=route_ahead(route, s0), command=Command.STRAIGHT, ground_truth=gt)


def test_neuroncap_command_on_the_junction_routes():
    lay = make_junction()
    assert neuroncap_command(0.0, 0.0, 0.0, 8.0, lay.routes["left"]) == Command.STRAIGHT
    assert neuroncap_command(40.0, 0.0, 0.0, 8.0, lay.routes["left"]) == Command.LEFT
    assert neuroncap_command(40.0, 0.0, 0.0, 8.0, lay.routes["right"]) == Command.RIGHT
    assert neuroncap_command(40.0, 0.0, 0.0, 8.0, lay.routes["straight"]) == Command.STRAIGHT


def test_route_frame_round_trip():
    lay = make_junction()
    frame = RouteFrame(route_ahead(lay.routes["left"], 30.0))
    s = np.linspace(5.0, 60.0, 12)
    pts = frame.position(s, 0.7)
    s2, l2 = frame.project(pts)
    assert np.allclose(s2, s, atol=0.05) and np.allclose(l2, 0.7, atol=0.05)


def test_no_action_and_constant_velocity_keep_speed():
    for name in ("no_action", "constant_velocity"):
        p = build_planner({"name": name})
        assert not needs_images(p)
        p.reset()
        traj = p.plan(_obs(speed=10.0)).trajectory
        assert traj.shape == (6, 2)
        assert np.allclose(traj[:, 0], 10.0 * 0.5 * np.arange(1, 7), atol=0.05)
        assert np.allclose(traj[:, 1], 0.0, atol=0.05)


def test_expert_cruises_on_an_empty_road_and_avoids_a_stopped_car():
    p = build_planner({"name": "expert"})
    assert p.privileged and not needs_images(p)
    p.reset()
    free = p.plan(_obs(speed=12.0)).trajectory
    assert np.allclose(np.diff(np.r_[0.0, free[:, 0]]), 6.0, atol=0.1)   # 12 m/s, in lane
    assert np.abs(free[:, 1]).max() < 0.05
    p.reset()
    # A stopped car 35 m ahead in the ego lane; the outer lane is free: move right, keep speed.
    plan = p.plan(_obs(speed=12.0, boxes=[(35.0, 0.0, 0.8, 4.6, 1.9, 1.6, 0.0)])).trajectory
    assert plan[-1, 1] < -2.5 and plan[-1, 0] > 30.0
    p.reset()
    # Both neighbouring lanes blocked too: brake in lane instead.
    walls = [(35.0, lat, 0.8, 4.6, 1.9, 1.6, 0.0) for lat in (0.0, -3.5, 3.5)]
    stop = p.plan(_obs(speed=12.0, boxes=walls)).trajectory
    assert np.abs(stop[:, 1]).max() < 0.3
    # (jerk-limited where that is clear: slower every 0.5 s step, short of the cars)
    steps = np.diff(np.r_[0.0, stop[:, 0]])
    assert stop[-1, 0] < 30.0 and steps[0] < 6.0 and np.all(np.diff(steps) < 0) and steps[-1] < 2.0


def test_unknown_planner_is_an_error():
    with pytest.raises(ValueError, match="unknown planner"):
        build_planner({"name": "magic"})
