"""The closed loop on the real worlds, tracker and planners (short runs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from head_on import head_on_scenario

from bridgead.interface import Plan
from campaigns.jobs import plan_jobs
from campaigns.runner import RunOptions, execute_run, shift_waypoints
from campaigns.schema import load_campaign, parse_campaign

ROOT = Path(__file__).resolve().parents[1]

HEAD_ON = """\
name: head-on
seed: 3
runs_per_scenario: 1
duration_s: 6
planner: {name: no_action}
controller: {name: mpc}
scenarios:
""" + head_on_scenario() + """\
  - id: miss
    type: frontal
    world: straight
    ego: {speed_mps: 10}
    actors:
      - {kind: car, target: true, waypoints: [[0, 70, 7.0], [10, -10, 7.0]]}   # in the far lane
"""


@pytest.fixture(scope="module")
def head_on():
    return parse_campaign(HEAD_ON, "head_on.yaml")


def test_reference_impact_speed_of_a_head_on_is_the_closing_speed(head_on):
    job = plan_jobs(head_on)[0]
    row = execute_run(head_on, job, RunOptions(keep_trajectory=False))
    assert row["status"] == "ok", row["error"]
    assert row["collided"] and row["collision_with_target"]
    assert row["v_r"] == pytest.approx(18.0, abs=0.3)
    assert row["v_i"] == pytest.approx(row["v_r"])          # no_action is its own reference
    assert row["nns"] == pytest.approx(0.0, abs=0.1)
    assert row["distance_m"] == row["ref_distance_m"]
    # progress is relative to the expert reference, which brakes and swerves for the car
    assert row["progress"] == pytest.approx(row["distance_m"] / row["expert_distance_m"])
    assert row["redraws"] == 0


def test_a_threat_that_never_hits_is_a_reported_error(head_on):
    c = head_on.model_copy(update={"max_redraws": 1})
    job = [j for j in plan_jobs(c) if j.scenario_id == "miss"][0]
    row = execute_run(c, job, RunOptions(keep_trajectory=False))
    assert row["status"] == "error" and "did not collide in 2 jitter draws" in row["error"]


def test_a_nan_plan_is_an_error_row_not_a_crash(head_on, monkeypatch):
    class NaNPlanner:
        name, privileged, needs_images = "nan", False, False

        def reset(self):
            pass

        def plan(self, observation):
            return Plan(trajectory=np.full((6, 2), np.nan))

    monkeypatch.setattr("campaigns.runner.build_planner", lambda spec: NaNPlanner())
    monkeypatch.setattr("campaigns.runner._WORKER_PLANNER", {})   # not kept for later tests' workers
    c = head_on.with_overrides(planner="expert")
    row = execute_run(c, plan_jobs(c)[0], RunOptions(keep_trajectory=False))
    assert row["status"] == "error"
    assert "NaN" in row["error"] and "Traceback" in row["error"]


def test_time_jitter_never_moves_waypoints_before_zero():
    wps = shift_waypoints([(0.0, 10.0, -4.0), (2.0, 10.0, 0.0), (4.0, 10.0, 4.0)], 1.0, 0.5, -1.0)
    assert wps[0] == pytest.approx((0.0, 11.0, -1.5))
    assert [w[0] for w in wps] == pytest.approx([0.0, 1.0, 3.0])


def test_time_jitter_delays_a_moving_script_without_a_standing_start():
    # Delayed by 0.5 s, a script moving at 1 m/s from t = 0 is 0.5 m back along its
    # line at t = 0, already moving: it reaches its first waypoint at 0.5 s.
    wps = shift_waypoints([(0.0, 5.0, 0.0), (1.0, 6.0, 1.0)], 0.0, 0.0, 0.5)
    assert np.asarray(wps) == pytest.approx(np.array([(0.0, 4.5, -0.5), (0.5, 5.0, 0.0), (1.5, 6.0, 1.0)]))
    # A script that begins standing still keeps standing through the delay.
    held = shift_waypoints([(0.0, 5.0, 0.0), (1.0, 5.0, 0.0), (2.0, 6.0, 0.0)], 0.0, 0.0, 0.5)
    assert np.asarray(held) == pytest.approx(np.array([(0.5, 5.0, 0.0), (1.5, 5.0, 0.0), (2.5, 6.0, 0.0)]))


@pytest.fixture(scope="module")
def ncap_expert():
    return load_campaign(ROOT / "campaigns" / "ncap.yaml").with_overrides(planner="expert", runs=1)


def test_expert_avoids_stationary_obstacles_and_drives_on(ncap_expert):
    jobs = [j for j in plan_jobs(ncap_expert) if ncap_expert.scenario(j.scenario_id).type == "stationary"]
    assert len(jobs) >= 5
    for job in jobs:
        row = execute_run(ncap_expert, job, RunOptions(keep_trajectory=False))
        assert row["status"] == "ok", row["error"]
        assert not row["collided"], (job.scenario_id, row["v_i"])
        assert row["nns"] == 5.0
        # passed it, did not stop: against no_action's distance (progress is the expert's own: 1)
        assert row["distance_m"] >= 0.8 * row["ref_distance_m"], job.scenario_id
        assert row["progress"] == 1.0
        assert not row["offroad"], job.scenario_id
        assert row["max_lateral_offset_m"] > 1.5, job.scenario_id        # it swerved around


def test_expert_keeps_cruising_on_control_runs(ncap_expert):
    # The non-trivial control scenarios (the empty straight roads add nothing but time).
    wanted = ("control-traffic-other-lanes", "control-curve", "control-junction-left",
              "control-junction-right")
    jobs = [j for j in plan_jobs(ncap_expert) if j.scenario_id in wanted]
    assert len(jobs) == len(wanted)
    for job in jobs:
        row = execute_run(ncap_expert, job, RunOptions(keep_trajectory=False))
        assert row["status"] == "ok", row["error"]
        assert not row["collided"] and not row["offroad"], job.scenario_id
        cruise = row["distance_m"] / row["ref_distance_m"]       # against no_action's distance
        if "junction" in job.scenario_id:
            # it slows for the 12-15 m radius turn (its lateral-acceleration limit); no_action
            # drives through at its initial speed
            assert 0.8 <= cruise <= 1.05, (job.scenario_id, cruise)
        else:
            assert cruise == pytest.approx(1.0, abs=0.1), (job.scenario_id, cruise)
        assert row["nns"] is None
        assert row["max_lateral_offset_m"] < 0.8, job.scenario_id       # stayed in its lane


def test_no_action_needs_few_redraws_on_every_shipped_threat():
    """A seeded subset (run 0 of each threat scenario); the full sweep is
    `python -m campaigns.redraw_sweep campaigns/ncap.yaml` (docs/campaigns.md)."""
    from campaigns.redraw_sweep import sweep
    total_draws = total_redraws = 0
    for name in ("ncap.yaml", "smoke.yaml"):
        out = sweep(load_campaign(ROOT / "campaigns" / name), runs=1)
        total_draws += out["draws"]
        total_redraws += out["redraws"]
        for sid, s in out["by_scenario"].items():
            assert s["failed"] == 0, sid
    assert total_redraws * 5 <= total_draws, (total_redraws, total_draws)


# ---------------------------------------------------------------------- run length

LATE = """\
name: late-threats
seed: 1
runs_per_scenario: 1
duration_s: 2
planner: {name: no_action}
controller: {name: mpc}
scenarios:
  - id: head-on-late
    type: frontal
    world: straight
    ego: {speed_mps: 10}
    actors:   # 8 m/s towards the ego: it arrives well after duration_s
      - {kind: car, target: true, waypoints: [[0, 70, 0], [10, -10, 0]]}
  - id: crossing
    type: vru
    world: straight
    ego: {speed_mps: 10}
    actors:   # walks across the ego's lane 40 m ahead: in its path at 2 s, clear by about 4 s
      - {kind: pedestrian, target: true, waypoints: [[0, 40, -6.0], [6, 40, 6.0]]}
"""


@pytest.fixture(scope="module")
def late():
    return parse_campaign(LATE, "late.yaml")


def _stop_run(campaign, scenario_id: str):
    import time

    from campaigns.planners.simple import StopPlanner
    from campaigns.runner import draw_jitter, simulate
    sc = campaign.scenario(scenario_id)
    return simulate(campaign, sc, draw_jitter(sc, 0, 0), StopPlanner(), time.perf_counter() + 600)


def test_a_threat_that_arrives_after_duration_s_still_collides(late):
    """Braking to a standstill at once does not escape an oncoming car that arrives after
    duration_s: the run goes on while the car is in the ego's path, and the impact counts."""
    from campaigns.run_length import EXTENSION_CAP_S
    res = _stop_run(late, "head-on-late")
    assert res.collided
    assert 2.0 < res.collision.time < 2.0 + EXTENSION_CAP_S
    assert res.collision.impact_speed == pytest.approx(8.0, abs=0.5)   # the car's speed: the ego stands
    row = execute_run(late, plan_jobs(late)[0], RunOptions(keep_trajectory=False))
    assert row["status"] == "ok", row["error"]
    assert row["collided"] and row["collision_time_s"] > 2.0   # no_action too, in the extension


def test_a_target_that_has_crossed_the_path_ends_the_run(late):
    from campaigns.run_length import EXTENSION_CAP_S
    res = _stop_run(late, "crossing")
    assert not res.collided
    # The pedestrian's far side (l = +0.3 m) clears the ego's band (|l| <= 0.93 + 0.5 m) at
    # about t = 3.8 s: the run ends there, past duration_s and before the cap.
    assert 3.0 < res.sim_time < 4.5 < 2.0 + EXTENSION_CAP_S, res.sim_time


def test_a_run_without_a_threat_in_its_path_ends_at_duration_s(head_on):
    job = [j for j in plan_jobs(head_on) if j.scenario_id == "miss"][0]
    sc = head_on.scenario("miss")
    import time

    from campaigns.planners.simple import NoActionPlanner
    from campaigns.runner import draw_jitter, simulate
    res = simulate(head_on, sc, draw_jitter(sc, job.seed, 0), NoActionPlanner(), time.perf_counter() + 600)
    assert res.sim_time == pytest.approx(6.0)             # the car in the far lane is clear


def test_the_threat_watch_in_route_coordinates():
    """ThreatWatch's rule on hand-placed targets: ahead in the band, beside it, behind."""
    from campaigns.run_length import ThreatWatch
    from worlds import ActorSpec, build_world

    def unresolved(s: float, l: float, waypoints=None) -> bool:
        wps = waypoints or [(0.0, s, l)]
        world = build_world("straight", actors=[ActorSpec(kind="car", waypoints=wps, target=True)],
                            ego_speed=0.0, render_size=None)
        try:
            return ThreatWatch(world, 0.0, 2.0).unresolved()
        finally:
            world.close()

    assert unresolved(30.0, 0.0)                  # stopped in the lane ahead: never resolved
    assert not unresolved(30.0, 3.5)              # stopped in the next lane: clear of the path
    assert unresolved(30.0, 2.2)                  # its near side (2.2 - 0.93 m) is inside the margin
    assert not unresolved(-10.0, 0.0)             # behind the ego, not closing in
    assert unresolved(-10.0, 0.0, [(0.0, -10.0, 0.0), (2.0, 10.0, 0.0)])   # closing in from behind
    assert unresolved(30.0, 3.5, [(0.0, 30.0, 3.5), (1.5, 20.0, 0.0)])     # about to cut in
