"""The closed loop on the real worlds, tracker and planners (short runs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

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
  - id: head-on
    type: frontal
    world: straight
    ego: {speed_mps: 10}
    actors:
      - {kind: car, target: true, waypoints: [[0, 70, 0], [10, -10, 0]]}   # 8 m/s towards the ego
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
    assert row["progress"] == pytest.approx(1.0)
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
    assert shift_waypoints([(0.0, 5.0, 0.0), (1.0, 6.0, 0.0)], 0, 0, 0.5)[0][0] == 0.5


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
        assert row["progress"] >= 0.8, (job.scenario_id, row["progress"])   # passed it, did not stop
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
        assert row["progress"] == pytest.approx(1.0, abs=0.1), (job.scenario_id, row["progress"])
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
