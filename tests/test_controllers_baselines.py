"""Pure pursuit and Stanley, the reference handling every tracker shares, bad references
and bad configs."""

import dataclasses
import math

import numpy as np
import pytest

from controllers import TRACKER_NAMES, build_tracker
from controllers.bicycle_plant import BicyclePlant
from controllers.config import ConfigError, load_config
from controllers.harness import run_tracking
from controllers.interface import InvalidReference, Reference, Tracker, VehicleState
from controllers.maneuvers import build_maneuver
from controllers.timed_path import TimedPath


@pytest.mark.parametrize("name", TRACKER_NAMES)
def test_every_tracker_is_built_by_name_with_the_protocol(name):
    tracker = build_tracker(name)
    assert isinstance(tracker, Tracker) and tracker.name == name and tracker.dt == pytest.approx(0.05)


@pytest.mark.parametrize("name, maneuver, bound", [
    ("pure_pursuit", "double_lane_change", 0.3), ("pure_pursuit", "curve", 0.2),
    ("stanley", "double_lane_change", 0.4), ("stanley", "curve", 0.3)])
def test_baselines_follow_maneuvers_on_the_test_plant(name, maneuver, bound):
    tracker = build_tracker(name)
    metrics, _ = run_tracking(BicyclePlant(tracker.vehicle), tracker, build_maneuver(maneuver, 12.0))
    assert metrics["fallback_steps"] == 0
    assert metrics["lateral_rms_m"] < bound and metrics["speed_rms_mps"] < 0.3


def test_speed_loop_stops_the_car_for_a_stopping_plan():
    tracker = build_tracker("pure_pursuit")
    metrics, log = run_tracking(BicyclePlant(tracker.vehicle), tracker, build_maneuver("hard_stop", 12.0))
    assert abs(log.x[-1] - log.x[-10]) < 0.05          # standing still at the end
    assert metrics["speed_rms_mps"] < 2.0


# -- references ---------------------------------------------------------------------------

@pytest.mark.parametrize("t, xy, message", [
    ([0.0, 0.5, 1.0], [[0, 0], [5, np.nan], [10, 0]], "NaN"),
    ([0.0], [[0, 0]], "at least 2"),
    ([0.0, 0.5, 0.5], [[0, 0], [5, 0], [10, 0]], "not strictly increasing at index 2"),
    ([0.0, 0.5, 1.0], [[0, 0], [5, 0], [60, 0]], "jumps 55.0 m"),
    ([0.0, 0.5], [[0, 0, 0], [1, 1, 1]], "shapes"),
])
def test_bad_references_are_rejected_with_a_clear_error(t, xy, message):
    ref = Reference(t=np.asarray(t, dtype=float), xy=np.asarray(xy, dtype=float))
    with pytest.raises(InvalidReference, match=message):
        ref.validate()
    with pytest.raises(InvalidReference):
        TimedPath(ref)


@pytest.mark.parametrize("name", TRACKER_NAMES)
def test_a_bad_reference_inside_the_loop_brakes_and_is_reported(name):
    tracker = build_tracker(name)
    state = VehicleState(0.0, 0.0, 0.0, 10.0, steering=0.01)
    tracker.reset(state)
    bad = Reference(t=np.array([0.0, 0.5, 1.0]), xy=np.array([[0.0, 0.0], [5.0, np.nan], [10.0, 0.0]]))
    act = tracker.step(state, bad)
    assert tracker.last_info.status.startswith("fallback: invalid reference")
    assert act.acceleration < -1.0 and math.isfinite(act.steering)


def test_timed_path_extends_a_moving_plan_and_holds_a_stopping_one():
    t = np.arange(0.0, 3.01, 0.5)
    moving = TimedPath(Reference(t=t, xy=np.stack([10 * t, 0 * t], axis=1)))
    xy, yaw, v, _ = moving.sample(np.array([4.0]))
    assert xy[0, 0] == pytest.approx(40.0, abs=0.1) and v[0] == pytest.approx(10.0, abs=0.05)
    s = np.where(t < 2.0, 10 * t - 2.5 * t ** 2, 10.0)     # decelerates to a stop at 10 m at t = 2 s
    stopping = TimedPath(Reference(t=t, xy=np.stack([s, 0 * t], axis=1)), fallback_yaw=0.0)
    xy, yaw, v, _ = stopping.sample(np.array([2.5, 5.0]))
    np.testing.assert_allclose(xy[:, 0], 10.0, atol=0.05)
    np.testing.assert_allclose(v, 0.0, atol=0.05)
    assert np.all(np.abs(yaw) < 1e-6)                      # heading carried through the stop
    assert np.all(np.diff(stopping.xy[:, 0]) >= -1e-3)       # no overshoot backwards


def test_timed_path_with_given_speeds_uses_them():
    t = np.array([0.0, 1.0, 2.0])
    xy = np.array([[0.0, 0.0], [5.0, 0.0], [15.0, 0.0]])
    path = TimedPath(Reference(t=t, xy=xy, v=np.array([4.0, 7.0, 10.0])))
    assert path.sample(np.array([1.0]))[2][0] == pytest.approx(7.0)


# -- configs --------------------------------------------------------------------------------

def _write(tmp_path, text):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("name, text, field", [
    ("mpc", "weights:\n  lateral: -1.0\n", "weights.lateral"),
    ("mpc", "horizon_steps: 1\n", "horizon_steps"),
    ("mpc", "weights:\n  laterall: 1.0\n", "weights.laterall"),
    ("mpc", "vehicle:\n  max_steer_rad: 3.0\n", "vehicle.max_steer_rad"),
    ("pure_pursuit", "lookahead_min_m: 0\n", "lookahead_min_m"),
    ("stanley", "speed:\n  kp: banana\n", "speed.kp"),
])
def test_invalid_config_fields_are_named(tmp_path, name, text, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        load_config(name, _write(tmp_path, text))
    with pytest.raises(ConfigError):
        build_tracker(name, _write(tmp_path, text))


def test_unknown_tracker_and_missing_file_are_errors(tmp_path):
    with pytest.raises(ConfigError, match="unknown tracker 'lqr'"):
        build_tracker("lqr")
    with pytest.raises(ConfigError, match="does not exist"):
        build_tracker("mpc", tmp_path / "nope.yaml")


def test_config_file_overrides_the_defaults(tmp_path):
    tracker = build_tracker("mpc", _write(tmp_path, "horizon_steps: 12\nstep_s: 0.15\n"))
    assert tracker.N == 12 and tracker.h == pytest.approx(0.15)
    state = VehicleState(0.0, 0.0, 0.0, 10.0)
    tracker.reset(state)
    t = np.arange(0.0, 3.01, 0.5)
    tracker.step(dataclasses.replace(state), Reference(t=t, xy=np.stack([10 * t, 0 * t], axis=1)))
    assert tracker.last_info.status == "ok" and tracker.last_info.predicted_xy.shape == (13, 2)


def test_the_same_plan_handed_again_is_not_rebuilt_but_a_new_one_is():
    tracker = build_tracker("pure_pursuit")
    state = VehicleState(0.0, 0.0, 0.0, 10.0)
    tracker.reset(state)
    t = np.arange(0.0, 3.01, 0.5)
    xy = np.stack([10 * t, 0 * t], axis=1)
    tracker.step(state, Reference(t=t, xy=xy))
    first = tracker._path
    tracker.step(dataclasses.replace(state, t=0.05), Reference(t=t.copy(), xy=xy.copy()))
    assert tracker._path is first
    tracker.step(dataclasses.replace(state, t=0.1), Reference(t=t + 0.5, xy=xy))
    assert tracker._path is not first


def test_config_files_are_read_by_content_each_time(tmp_path):
    """load_config parses a text once per process (controllers.config._load_yaml), but reads
    the file on every call: an edited file gives the edited config, and a caller changing its
    copy of the parsed data changes nothing for the next one."""
    path = _write(tmp_path, "horizon_steps: 12\n")
    first = load_config("mpc", path)
    assert first.horizon_steps == 12 and load_config("mpc", path) == first
    path.write_text("horizon_steps: 14\n")
    assert load_config("mpc", path).horizon_steps == 14
    path.write_text("horizon_steps: 12\n")
    assert load_config("mpc", path).horizon_steps == 12
    from controllers.config import _load_yaml
    data = _load_yaml("weights:\n  lateral: 3.0\n")
    data["weights"]["lateral"] = -1.0
    assert _load_yaml("weights:\n  lateral: 3.0\n") == {"weights": {"lateral": 3.0}}
