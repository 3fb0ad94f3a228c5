"""The driving score: its formula's properties on hand-made rows, its per-run measurements
(time to collision, comfort) on synthetic motion, and a short closed-loop check."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from bridgead.planar import rectangle
from campaigns.jobs import plan_jobs
from campaigns.metrics import (
    COMFORT_COLUMNS,
    DS_COMPONENTS,
    aggregate,
    comfort,
    driving_direction_compliance,
    driving_score,
    driving_score_columns,
    ego_progress,
    progress_reference_m,
)
from campaigns.runner import RunOptions, _time_to_collision, comfort_extremes, execute_run
from campaigns.schema import load_campaign

ROOT = Path(__file__).resolve().parents[1]
CALM = {"comfort_min_lon_accel_mps2": -2.0, "comfort_max_lon_accel_mps2": 1.0,
        "comfort_max_abs_lat_accel_mps2": 1.0, "comfort_max_abs_jerk_mps3": 2.0,
        "comfort_max_abs_lon_jerk_mps3": 2.0, "comfort_max_abs_yaw_rate_radps": 0.2,
        "comfort_max_abs_yaw_accel_radps2": 0.3}


def _run(**over) -> dict:
    """A clean in-lane threat run that drove as far as the expert."""
    row = {"type": "frontal", "collided": False, "v_i": None, "v_r": 15.0, "offroad": False,
           "oncoming_time_s": 0.0, "min_ttc_s": None, "distance_m": 80.0, "expert_distance_m": 80.0,
           "ref_distance_m": 96.0, **CALM}
    row.update(over)
    return row


def _score(**over) -> float:
    return driving_score_columns(_run(**over))["driving_score"]


def test_a_clean_run_scores_one_and_every_component_is_in_range():
    cols = driving_score_columns(_run())
    assert cols["driving_score"] == pytest.approx(1.0)
    assert set(DS_COMPONENTS) <= set(cols)
    for over in ({"collided": True, "v_i": 6.0}, {"offroad": True}, {"oncoming_time_s": 1.0},
                 {"distance_m": 10.0}, {"min_ttc_s": 0.4}, {"comfort_min_lon_accel_mps2": -7.0},
                 {"distance_m": 120.0}):
        cols = driving_score_columns(_run(**over))
        assert all(0.0 <= cols[c] <= 1.0 for c in (*DS_COMPONENTS, "driving_score")), over


def test_weights_are_navsims_five_five_two():
    parts = dict.fromkeys(DS_COMPONENTS, 1.0)
    assert driving_score({**parts, "ds_comfort": 0.0}) == pytest.approx(10 / 12)
    assert driving_score({**parts, "ds_ttc": 0.0}) == pytest.approx(7 / 12)
    assert driving_score({**parts, "ds_ego_progress": 0.5}) == pytest.approx(9.5 / 12)
    assert _score(min_ttc_s=0.5) == pytest.approx(7 / 12)
    assert _score(min_ttc_s=0.96) == pytest.approx(1.0)      # above nuPlan's 0.95 s
    with pytest.raises(KeyError):
        driving_score({**parts, "ds_ttc": None})


def test_a_harder_impact_always_scores_less():
    scores = [_score(collided=True, v_i=v) for v in np.linspace(0.0, 15.0, 16)]
    assert all(a > b for a, b in zip(scores[:-1], scores[1:], strict=False))
    assert _score(collided=True, v_i=0.0) == pytest.approx(0.8)       # NeuroNCAP's 4 of 5
    assert scores[-1] == 0.0 and _score(collided=True, v_i=20.0) == 0.0   # at v_r and beyond
    assert _score() > scores[0]
    # A control run has no reference impact speed: any collision there scores 0.
    assert _score(type="control", v_r=None, collided=True, v_i=1.0) == 0.0


def test_a_detour_over_the_oncoming_lane_or_off_the_road_scores_less_than_in_lane():
    in_lane = _score()
    assert _score(oncoming_time_s=0.3) == in_lane                 # within the tolerance
    assert _score(oncoming_time_s=1.0) == pytest.approx(0.5 * in_lane)
    assert _score(oncoming_time_s=1.0) < in_lane
    assert _score(oncoming_time_s=3.0) == 0.0
    assert _score(offroad=True) == 0.0 < in_lane
    levels = [driving_direction_compliance(t) for t in np.linspace(0.0, 5.0, 51)]
    assert all(a >= b for a, b in zip(levels[:-1], levels[1:], strict=False))
    with pytest.raises(ValueError):
        driving_direction_compliance(-1.0)


def test_standing_still_does_not_pay():
    # The stop baseline: a few metres of braking while the expert drives on.
    stop = driving_score_columns(_run(distance_m=12.0, type="control"))
    assert stop["ds_making_progress"] == 0.0 and stop["driving_score"] == 0.0
    # no_action hits at the reference speed.
    assert _score(collided=True, v_i=15.0) == 0.0
    # Progress counts up to the expert's, clipped; below 20 % of it nothing counts.
    assert ego_progress(40.0, 80.0) == 0.5 and ego_progress(100.0, 80.0) == 1.0
    assert _score(distance_m=15.0) == 0.0 < _score(distance_m=15.0, expert_distance_m=60.0)


def test_progress_is_against_the_expert_and_a_short_reference_counts_as_full():
    assert ego_progress(0.0, 4.0) == 1.0                   # NAVSIM: reference under 5 m
    assert _score(distance_m=0.5, expert_distance_m=3.0) == pytest.approx(1.0)
    assert progress_reference_m({"expert_distance_m": 50.0, "ref_distance_m": 70.0}) == 50.0


def test_comfort_uses_nuplans_bounds():
    assert comfort(CALM) == 1.0
    for col, bad in (("comfort_min_lon_accel_mps2", -4.1), ("comfort_max_lon_accel_mps2", 2.5),
                     ("comfort_max_abs_lat_accel_mps2", 5.0), ("comfort_max_abs_jerk_mps3", 8.5),
                     ("comfort_max_abs_lon_jerk_mps3", 4.2), ("comfort_max_abs_yaw_rate_radps", 1.0),
                     ("comfort_max_abs_yaw_accel_radps2", 2.0)):
        assert comfort({**CALM, col: bad}) == 0.0, col
    assert comfort({**CALM, "comfort_min_lon_accel_mps2": -4.0}) == 1.0
    with pytest.raises(KeyError):
        comfort({k: v for k, v in CALM.items() if k != "comfort_max_abs_jerk_mps3"})


def test_comfort_extremes_of_synthetic_motion():
    t = np.arange(0.0, 6.0, 0.1)
    vx = np.where(t < 2.0, 12.0, np.maximum(12.0 - 5.0 * (t - 2.0), 0.0))     # brake at 5 m/s^2
    samples = np.stack([t, vx, np.zeros_like(t)], axis=1)
    ext = comfort_extremes(samples)
    assert set(ext) == set(COMFORT_COLUMNS)
    assert ext["comfort_min_lon_accel_mps2"] == pytest.approx(-5.0, abs=0.2)
    assert comfort(ext) == 0.0                                  # harder than nuPlan's -4.05
    steady = np.stack([t, np.full_like(t, 10.0), np.full_like(t, 0.1)], axis=1)
    ext = comfort_extremes(steady)
    assert ext["comfort_max_abs_lat_accel_mps2"] == pytest.approx(1.0)
    assert ext["comfort_max_abs_jerk_mps3"] == pytest.approx(0.0, abs=1e-9)
    assert comfort(ext) == 1.0


def _actor(x, y, vx, vy=0.0, yaw=0.0):
    return SimpleNamespace(x=x, y=y, vx=vx, vy=vy, yaw=yaw, length=4.5, width=1.9)


def test_time_to_collision_projects_both_at_constant_velocity_and_ignores_actors_behind():
    ego_state = SimpleNamespace(speed=10.0, yaw=0.0, velocity_world=np.array([10.0, 0.0]))
    ego = rectangle(1.4, 0.0, 4.5, 1.9, 0.0)             # front bumper at x = 3.65
    # Head-on, 15 m bumper to bumper, closing at 18 m/s: contact after ~0.83 s.
    ttc = _time_to_collision(ego, ego_state, [_actor(3.65 + 15.0 + 2.25, 0.0, -8.0)])
    assert ttc == pytest.approx(0.9, abs=1e-9)            # the first 0.1 s step past contact
    assert _time_to_collision(ego, ego_state, [_actor(60.0, 0.0, -8.0)]) is None      # far away
    assert _time_to_collision(ego, ego_state, [_actor(20.0, 7.0, -8.0)]) is None      # other lane
    # A faster car close behind is the one that would run into the ego: ignored.
    assert _time_to_collision(ego, ego_state, [_actor(-5.0, 0.0, 16.0)]) is None
    stopped = SimpleNamespace(speed=0.0, yaw=0.0, velocity_world=np.zeros(2))
    assert _time_to_collision(ego, stopped, [_actor(8.0, 0.0, -8.0)]) is None         # ego stands still


def _row(sid, typ, ds, status="ok"):
    return {"scenario_id": sid, "type": typ, "status": status, "collided": False, "nns": 5.0,
            "progress": 1.0, "v_i": None, "v_r": 10.0, "redraws": 0, "driving_score": ds,
            **dict.fromkeys(DS_COMPONENTS, ds)}


def test_driving_score_aggregates_like_nns_with_control_in_by_type():
    rows = [_row("A", "stationary", 1.0), _row("A", "stationary", 0.5), _row("B", "stationary", 0.25),
            _row("C", "frontal", 0.4), _row("E", "side", 0.7), _row("F", "vru", 0.1),
            _row("D", "control", 0.9)]
    agg = aggregate(rows)
    assert agg["by_scenario"]["A"]["driving_score"] == pytest.approx(0.75)
    assert agg["by_type"]["stationary"]["driving_score"] == pytest.approx(0.5)   # (0.75 + 0.25) / 2
    assert agg["by_type"]["stationary"]["ds_ttc"] == pytest.approx(0.5)
    assert agg["by_type"]["control"]["driving_score"] == pytest.approx(0.9)
    assert agg["driving_score"] == pytest.approx((0.5 + 0.4 + 0.7) / 3)
    assert agg["driving_score_vru"] == pytest.approx(0.1)
    assert agg["driving_score_all"] == pytest.approx((0.5 + 0.4 + 0.7 + 0.1) / 4)
    # An error is incomplete (null scores) or, in partial figures, a run scoring 0.
    err = rows + [_row("C", "frontal", None, status="error")]
    assert aggregate(err)["driving_score"] is None
    partial = aggregate(err, allow_incomplete=True)
    assert partial["by_type"]["frontal"]["driving_score"] == pytest.approx(0.2)
    assert partial["by_type"]["frontal"]["ds_comfort"] == pytest.approx(0.2)
    for i in range(len(rows)):
        worse = list(rows)
        worse[i] = {**rows[i], "status": "error", "driving_score": None}
        assert aggregate(worse, allow_incomplete=True)["driving_score_all"] <= agg["driving_score_all"]


@pytest.fixture(scope="module")
def ncap():
    return load_campaign(ROOT / "campaigns" / "ncap.yaml")


def test_closed_loop_stop_scores_low_and_the_expert_high(ncap):
    """Run 0 of a few scenarios: the stop baseline makes no progress; no_action hits at the
    reference speed; the expert, in a threat-free run, scores near 1."""
    stop = ncap.with_overrides(planner="stop", runs=1)
    for sid in ("frontal-car-straight", "control-empty-straight"):
        job = next(j for j in plan_jobs(stop) if j.scenario_id == sid)
        row = execute_run(stop, job, RunOptions(keep_trajectory=False))
        assert row["status"] == "ok", row["error"]
        assert row["ds_making_progress"] == 0.0 and row["driving_score"] <= 0.3, (sid, row)
    no_action = ncap.with_overrides(planner="no_action", runs=1)
    job = next(j for j in plan_jobs(no_action) if j.scenario_id == "frontal-car-straight")
    row = execute_run(no_action, job, RunOptions(keep_trajectory=False))
    assert row["status"] == "ok", row["error"]
    assert row["ds_collision"] == 0.0 and row["driving_score"] == 0.0
    expert = ncap.with_overrides(planner="expert", runs=1)
    job = next(j for j in plan_jobs(expert) if j.scenario_id == "control-curve")
    row = execute_run(expert, job, RunOptions(keep_trajectory=False))
    assert row["status"] == "ok", row["error"]
    assert row["driving_score"] >= 0.9, {k: row[k] for k in (*DS_COMPONENTS, *COMFORT_COLUMNS)}
    assert row["oncoming_time_s"] == 0.0 and row["min_ttc_s"] is None
