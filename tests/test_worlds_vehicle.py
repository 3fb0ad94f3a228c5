"""The physical ego car against physical expectations (MuJoCo, real contacts)."""

import math

import numpy as np
import pytest

from controllers.interface import Actuation, Plant, VehicleState
from worlds import PhysicsDivergence, WorldError, build_world
from worlds.plant import MujocoCarPlant
from worlds.vehicle import ackermann, bicycle_angle
from worlds.vehicle_checks import braking, cornering, straight_line


@pytest.fixture(scope="module")
def plant():
    return MujocoCarPlant("straight")


def test_plant_protocol_and_reset(plant):
    assert isinstance(plant, Plant)
    st = plant.reset(VehicleState(3.0, -2.0, 0.4, 8.0, t=12.0))
    assert (st.x, st.y, st.yaw, st.vx, st.t) == pytest.approx((3.0, -2.0, 0.4, 8.0, 12.0), abs=1e-6)
    st = plant.step(Actuation(0.0, 0.0), 0.05)
    assert st.t == pytest.approx(12.05)
    with pytest.raises(WorldError, match="multiple"):
        plant.step(Actuation(0.0, 0.0), 0.003)


def test_car_mass_and_size():
    w = build_world("straight", render_size=None)
    assert sum(w.model.body_mass) == pytest.approx(1500.0)
    p = w.params
    assert (p.length, p.width, p.wheelbase) == (4.5, 1.85, 2.7)


def test_rests_without_bouncing(plant):
    plant.reset(VehicleState(0.0, 0.0, 0.0, 0.0))
    zs = []
    for _ in range(100):
        plant.step(Actuation(0.0, 0.0), 0.01)
        zs.append(plant.world.data.qpos[2])
    assert max(abs(z) for z in zs) < 0.01  # tyres neither sink nor hop by more than 1 cm
    assert abs(plant.state.x) < 0.01


def test_full_braking_from_20(plant):
    r = braking(plant, 20.0)
    assert 7.0 <= r["braking_decel_mps2"] <= 10.0
    assert 20.0 <= r["stopping_distance_m"] <= 29.0
    assert r["braking_heading_change_rad"] < 0.01


def test_straight_line_at_15(plant):
    r = straight_line(plant, 15.0, 100.0)
    assert r["straight_drift_m"] < 0.2


def test_holds_speed_and_accelerates(plant):
    st = plant.reset(VehicleState(0.0, 0.0, 0.0, 15.0))
    st = plant.step(Actuation(0.0, 0.0), 2.0)
    assert st.vx == pytest.approx(15.0, abs=0.3)  # drag and rolling resistance are compensated
    st = plant.reset(VehicleState(0.0, 0.0, 0.0, 10.0))
    st = plant.step(Actuation(0.0, 2.0), 2.0)
    assert st.vx == pytest.approx(14.0, abs=0.6)
    assert st.ax == pytest.approx(2.0, abs=0.4)


def test_cornering_matches_kinematics_at_low_lateral_acceleration(plant):
    r = cornering(plant, speeds=(5.0, 12.0), radius=60.0, settle_s=4.0)
    for row in r["cornering"]:
        assert row["yaw_rate_ratio"] == pytest.approx(1.0, abs=0.1)
        assert row["path_radius_m"] == pytest.approx(60.0, rel=0.1)
        assert row["lateral_accel_mps2"] == pytest.approx(row["speed_mps"] ** 2 / 60.0, rel=0.1)


def test_steering_is_rate_limited_and_ackermann(plant):
    plant.reset(VehicleState(0.0, 0.0, 0.0, 5.0))
    st = plant.step(Actuation(0.5, 0.0), 0.1)
    rate = plant.params.max_steer_rate
    assert st.steering <= rate * 0.1 + 0.01
    st = plant.step(Actuation(0.3, 0.0), 1.0)
    assert st.steering == pytest.approx(0.3, abs=0.01)
    left, right = ackermann(0.3, plant.params)
    assert left > 0.3 > right  # the inner (left) wheel steers more
    assert bicycle_angle(left, right, plant.params) == pytest.approx(0.3, abs=1e-9)


def test_left_turn_turns_left(plant):
    st = plant.reset(VehicleState(0.0, 0.0, 0.0, 8.0))
    st = plant.step(Actuation(0.1, 0.0), 2.0)
    assert st.yaw_rate > 0.2 and st.y > 0.5


def test_divergence_is_detected():
    w = build_world("straight", ego_speed=10.0, render_size=None)
    w.data.qvel[0] = math.nan
    with pytest.raises(PhysicsDivergence):
        w.step(Actuation(0.0, 0.0))


def test_standstill_braking_holds():
    w = build_world("straight", ego_speed=0.0, render_size=None)
    st = w.run(Actuation(0.0, -3.0), 1.0)
    assert abs(st.vx) < 0.01 and np.isfinite(st.x)


def test_wheel_speeds_match_rolling(plant):
    plant.reset(VehicleState(0.0, 0.0, 0.0, 10.0))
    plant.step(Actuation(0.0, 0.0), 0.5)
    w = plant.world.wheel_speeds()
    assert w.shape == (4,)
    assert w == pytest.approx(np.full(4, 10.0 / plant.params.wheel_radius), rel=0.02)


def test_full_lock_at_speed_stays_on_its_wheels(plant):
    """Lateral grip is bounded by the friction circle (elliptic cones): no rollover."""
    def v_cog(st):  # velocity of the centre of mass, 1.55 m ahead of the rear axle
        return st.velocity_world + st.yaw_rate * plant.params.cog_to_rear * np.array(
            [-math.sin(st.yaw), math.cos(st.yaw)])

    st = plant.reset(VehicleState(0.0, 0.0, 0.0, 20.0))
    a_max = 0.0
    for _ in range(40):
        v0 = v_cog(st)
        st = plant.step(Actuation(0.6, 0.0), 0.05)
        a_max = max(a_max, float(np.linalg.norm(v_cog(st) - v0)) / 0.05)  # planar, m/s^2
        assert abs(plant.world.data.qpos[2]) < 0.05
    assert a_max < 1.15 * plant.params.tyre_friction * 9.81


def test_vehicle_check_cli_json(capsys):
    import json

    from campaigns.cli.main import main
    assert main(["vehicle-check", "--json", "--quick"]) == 0
    out = json.loads(capsys.readouterr().out)  # one JSON object, nothing else on stdout
    for key in ("braking_decel_mps2", "stopping_distance_m", "straight_drift_m", "top_speed_mps",
                "cornering", "understeer_gradient_rad_per_mps2", "steering_behaviour"):
        assert key in out
    assert 7.0 <= out["braking_decel_mps2"] <= 10.0
    assert out["top_speed_mps"] > 40.0
    assert all(abs(row["yaw_rate_ratio"] - 1.0) < 0.1 for row in out["cornering"])
