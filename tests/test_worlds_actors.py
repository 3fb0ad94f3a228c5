"""Scripted actors: specs, kinematic motion on the reference line, ground truth."""

import math

import numpy as np
import pytest

from controllers.interface import Actuation
from worlds import ACTOR_KINDS, ACTOR_SIZES, ActorSpec, WorldError, build_world


def test_all_kinds_have_realistic_sizes():
    assert set(ACTOR_KINDS) == {"car", "truck", "bus", "motorcycle", "cyclist", "pedestrian"}
    L = {k: ACTOR_SIZES[k][0] for k in ACTOR_KINDS}
    assert L["bus"] > L["truck"] > L["car"] > L["motorcycle"] > L["pedestrian"]
    assert 4.0 <= L["car"] <= 5.0 and 1.5 <= ACTOR_SIZES["pedestrian"][2] <= 1.9


def test_waypoints_interpolate_and_hold():
    spec = ActorSpec("car", [(1.0, 20.0, 0.0), (3.0, 40.0, 3.5)], actor_id=7)
    w = build_world("straight", actors=[spec], render_size=None)
    assert w.actor_future(7, [0.0])[0] == pytest.approx([20.0, 0.0])  # held before the first
    assert w.actor_future(7, [2.0])[0] == pytest.approx([30.0, 1.75])
    assert w.actor_future(7, [5.0])[0] == pytest.approx([40.0, 3.5])  # held after the last
    w.run(Actuation(0.0, 0.0), 2.0)
    a = w.actor_states()[0]
    assert (a.x, a.y) == pytest.approx((30.0, 1.75), abs=1e-6)
    assert (a.vx, a.vy) == pytest.approx((10.0, 1.75), abs=1e-6)
    assert a.yaw == pytest.approx(math.atan2(1.75, 10.0), abs=1e-6)  # heading along its motion
    mid = w.model.body("actor0").mocapid[0]
    assert w.data.mocap_pos[mid][:2] == pytest.approx([30.0, 1.75], abs=0.01)


def test_static_actor_keeps_its_yaw_and_moving_actor_keeps_last_heading():
    static = ActorSpec("truck", [(0.0, 50.0, 3.5)], yaw=0.5)
    crosser = ActorSpec("pedestrian", [(0.0, 30.0, -7.0), (4.0, 30.0, 1.0)])
    w = build_world("straight", actors=[static, crosser], render_size=None)
    w.run(Actuation(0.0, 0.0), 1.0)
    s, p = w.actor_states()
    assert s.yaw == pytest.approx(0.5) and (s.vx, s.vy) == (0.0, 0.0)
    assert p.yaw == pytest.approx(math.pi / 2)  # walking left across the road
    assert [s.actor_id, p.actor_id] == [1, 2]   # ids assigned in order


def test_actor_on_curve_follows_the_bend():
    spec = ActorSpec("car", [(0.0, 60.0, 0.0), (10.0, 160.0, 0.0)])
    w = build_world("curve", actors=[spec], render_size=None)
    ref = w.reference_line
    xy = w.actor_future(1, [5.0])[0]
    assert xy == pytest.approx(ref.position(110.0, 0.0), abs=1e-9)
    tr = w.tracks[0]
    assert tr.yaw(5.0) == pytest.approx(ref.heading_at(110.0), abs=1e-3)
    assert np.linalg.norm(tr.velocity(5.0)) == pytest.approx(10.0, rel=1e-3)


def test_ground_truth_boxes_in_ego_frame():
    spec = ActorSpec("bus", [(0.0, 30.0, 3.5), (10.0, -70.0, 3.5)], target=True)
    w = build_world("straight", actors=[spec], ego_speed=0.0, render_size=None)
    gt = w.ground_truth()
    x, y, z, length, width, height, yaw = gt.boxes[0]
    assert (x, y) == pytest.approx((30.0, 3.5))
    assert (length, width, height) == ACTOR_SIZES["bus"] and z == pytest.approx(height / 2)
    assert abs(abs(yaw) - math.pi) < 1e-6            # oncoming
    assert gt.velocities[0] == pytest.approx([-10.0, 0.0])
    assert gt.classes == ["bus"] and gt.ids.tolist() == [1] and gt.is_target.tolist() == [True]


@pytest.mark.parametrize("spec, message", [
    (ActorSpec("tank", [(0.0, 10.0, 0.0)]), "kind 'tank'"),
    (ActorSpec("car", []), "non-empty"),
    (ActorSpec("car", [(0.0, 10.0)]), "t_s, s_m, l_m"),
    (ActorSpec("car", [(0.0, 10.0, 0.0), (0.0, 20.0, 0.0)]), "not strictly increasing"),
    (ActorSpec("car", [(0.0, float("nan"), 0.0)]), "NaN"),
    (ActorSpec("car", [(0.0, "ten", 0.0)]), "numbers"),
    (ActorSpec("car", [(0.0, 5000.0, 0.0)]), "outside the ground area"),
    (ActorSpec("car", [(0.0, 10.0, 0.0)], yaw=float("inf")), "yaw"),
])
def test_bad_actor_specs_raise(spec, message):
    with pytest.raises(WorldError, match=message):
        build_world("straight", actors=[spec], render_size=None)


def test_duplicate_ids_and_wrong_type_raise():
    a = ActorSpec("car", [(0.0, 10.0, 0.0)], actor_id=3)
    b = ActorSpec("car", [(0.0, 30.0, 0.0)], actor_id=3)
    with pytest.raises(WorldError, match="duplicate actor_id 3"):
        build_world("straight", actors=[a, b], render_size=None)
    with pytest.raises(WorldError, match="ActorSpec"):
        build_world("straight", actors=[{"kind": "car"}], render_size=None)
