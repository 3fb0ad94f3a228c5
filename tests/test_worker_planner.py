"""Workers keep their planner across runs (campaigns.runner.worker_planner): built once
per process and spec, reset by the loop at every run, so a run's row does not depend on
which runs its worker did before."""

from __future__ import annotations

import pytest

from campaigns import runner
from campaigns.jobs import plan_jobs
from campaigns.runner import RunOptions, execute_run, worker_planner
from campaigns.schema import parse_campaign
from campaigns.store import TIMING_COLUMNS

CAMPAIGN = """\
name: reuse
seed: 5
runs_per_scenario: 2
duration_s: 2.5
planner: {name: PLANNER}
controller: {name: mpc}
scenarios:
  - id: stopped-car
    type: stationary
    world: straight
    ego: {speed_mps: 12}
    actors:
      - {kind: car, target: true, waypoints: [[0, 30, 0]], jitter: {s_m: 2, l_m: 0.3}}
"""


def _comparable(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in TIMING_COLUMNS and not k.startswith("_")}


def test_one_planner_object_per_process_and_spec():
    a = worker_planner({"name": "expert"})
    assert worker_planner({"name": "expert"}) is a
    assert worker_planner({"name": "constant_velocity"}) is not a
    assert worker_planner({"name": "expert"}) is not a          # only the last spec is kept


@pytest.mark.parametrize("planner", ["expert", "bridgead"])
def test_a_reused_planner_gives_the_rows_of_a_fresh_one(planner):
    if planner == "bridgead":
        from bridgead.adapter import DEFAULT_CHECKPOINT
        if not DEFAULT_CHECKPOINT.is_file():
            pytest.skip("no shipped checkpoint")
    campaign = parse_campaign(CAMPAIGN.replace("PLANNER", planner), "reuse.yaml")
    first, second = plan_jobs(campaign)
    opts = RunOptions(keep_trajectory=False)
    runner._WORKER_PLANNER.clear()
    execute_run(campaign, first, opts)                 # the worker's earlier run
    used = next(iter(runner._WORKER_PLANNER.values()))
    reused = execute_run(campaign, second, opts)
    assert next(iter(runner._WORKER_PLANNER.values())) is used
    runner._WORKER_PLANNER.clear()                     # a fresh worker
    fresh = execute_run(campaign, second, opts)
    assert reused["status"] == fresh["status"] == "ok", (reused["error"], fresh["error"])
    assert _comparable(reused) == _comparable(fresh)
