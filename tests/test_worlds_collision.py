"""Collisions from MuJoCo contacts, impact speeds, and leaving the drivable area."""

import pytest

from controllers.interface import Actuation
from worlds import ActorSpec, build_world


def _drive_until_collision(world, actuation=None, limit_s=10.0):
    actuation = actuation or Actuation(0.0, 0.0)
    for _ in range(int(limit_s / world.dt)):
        world.step(actuation)
        if world.collision is not None:
            return world.collision
    return None


def test_crash_into_stationary_car_measures_ego_speed():
    w = build_world("straight", actors=[ActorSpec("car", [(0.0, 40.0, 0.0)], target=True, actor_id=5)],
                    ego_speed=12.0, render_size=None)
    c = _drive_until_collision(w)
    assert c is not None and c.actor_id == 5 and c.actor_kind == "car"
    assert c.impact_speed == pytest.approx(12.0, rel=0.1)
    # Contact where the ego's front bumper (3.65 m ahead of the rear axle) meets the car's rear.
    assert c.position[0] == pytest.approx(40.0 - 2.3, abs=0.2)


def test_head_on_crash_closing_speed():
    # Oncoming car in the ego lane at 8 m/s, ego at 10 m/s: closing speed 18 m/s.
    spec = ActorSpec("car", [(0.0, 80.0, 0.0), (10.0, 0.0, 0.0)])
    w = build_world("straight", actors=[spec], ego_speed=10.0, render_size=None)
    c = _drive_until_collision(w)
    assert c is not None
    assert c.impact_speed == pytest.approx(18.0, rel=0.1)
    assert c.actor_velocity == pytest.approx([-8.0, 0.0])


def test_side_crash_with_crossing_pedestrian():
    # Pedestrian crossing right to left at 1.5 m/s reaches the ego lane as the ego arrives.
    spec = ActorSpec("pedestrian", [(0.0, 30.0, -6.0), (4.0, 30.0, 0.0)])
    w = build_world("straight", actors=[spec], ego_speed=7.5, render_size=None)
    c = _drive_until_collision(w)
    assert c is not None and c.actor_kind == "pedestrian"
    assert c.impact_speed == pytest.approx((7.5 ** 2 + 1.5 ** 2) ** 0.5, rel=0.1)


def test_no_collision_with_traffic_in_other_lane():
    spec = ActorSpec("truck", [(0.0, 60.0, 3.5), (10.0, -40.0, 3.5)])
    w = build_world("straight", actors=[spec], ego_speed=10.0, render_size=None)
    assert _drive_until_collision(w, limit_s=6.0) is None


def test_offroad_detection():
    w = build_world("straight", ego_speed=10.0, render_size=None)
    assert not w.is_offroad()
    st = w.ego_state()
    from controllers.interface import VehicleState
    w.place_ego(VehicleState(st.x + 5, -4.9, 0.0, 10.0))  # right side beyond the kerb at y = -5.25
    assert w.is_offroad()
    w.place_ego(VehicleState(st.x + 5, -4.0, 0.0, 10.0))  # in the outer lane, 0.3 m inside the edge
    assert not w.is_offroad()


@pytest.mark.parametrize("l, hits", [(1.325, False), (1.10, True)])
def test_near_miss_is_not_a_collision(l, hits):
    """A pedestrian whose box stands 0.1 m beside the body's side is passed without contact
    (the tyre spheres are wider than the body but do not touch actors); 0.125 m overlap hits."""
    spec = ActorSpec("pedestrian", [(0.0, 20.0, l)])
    w = build_world("straight", actors=[spec], ego_speed=10.0, render_size=None)
    assert (_drive_until_collision(w, limit_s=3.0) is not None) == hits


def test_runs_are_deterministic():
    def run():
        spec = ActorSpec("cyclist", [(0.0, 30.0, -5.0), (3.0, 30.0, 2.0)])
        w = build_world("curve", actors=[spec], ego_speed=9.0, render_size=None)
        states = [w.step(Actuation(0.02 * (i % 7), 0.5)) for i in range(1500)]
        return states, w.collision
    (a, ca), (b, cb) = run(), run()
    assert a == b  # bitwise-equal states, step by step
    assert (ca is None) == (cb is None)
    if ca is not None:
        assert (ca.time, ca.impact_speed) == (cb.time, cb.impact_speed)


@pytest.mark.parametrize("n_actors", [1, 6])   # scalar actor poses (<= 4) and the vectorised path
def test_contact_gate_skips_only_scans_that_find_nothing(n_actors):
    # A classic world scans MuJoCo's contact list only when an actor is within reach of the
    # ego: scanning it every step as well must find no contact the world did not report,
    # and the first one in the same step.
    specs = [ActorSpec("pedestrian", [(0.0, 30.0, -6.0), (4.0, 30.0, 0.0)])]
    specs += [ActorSpec("car", [(0.0, 60.0 + 15 * i, 3.5), (10.0, 10.0 * i, 3.5)])
              for i in range(n_actors - 1)]
    w = build_world("straight", actors=specs, ego_speed=7.5, render_size=None)
    assert w._gate == "near"
    skipped = 0
    for _ in range(int(8.0 / w.dt)):
        w.advance(Actuation(0.0, 0.0))
        hit = w.contacts.first_ego_actor_contact(w.data)
        if w.collision is None:
            assert hit is None
        else:
            assert hit is not None and w.collision.actor_id == w.tracks[hit[0]].spec.actor_id
            break
        skipped += 1
    assert w.collision is not None and w.collision.actor_kind == "pedestrian"
    assert skipped > 100
