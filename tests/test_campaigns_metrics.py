"""NNS, its aggregation on hand-made rows, and stable seeds."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from campaigns.jobs import derive_seed, plan_jobs
from campaigns.metrics import aggregate, nns
from campaigns.schema import parse_campaign


def test_nns_formula():
    assert nns(False, None, None) == 5.0
    assert nns(True, 0.0, 10.0) == 4.0
    assert nns(True, 5.0, 10.0) == pytest.approx(2.0)
    assert nns(True, 10.0, 10.0) == 0.0
    assert nns(True, 14.0, 10.0) == 0.0          # faster than the reference: clipped at 0
    with pytest.raises(ValueError):
        nns(True, None, 10.0)
    with pytest.raises(ValueError):
        nns(True, 3.0, 0.0)


def _row(sid, typ, collided, n=None, progress=1.0, status="ok"):
    return {"scenario_id": sid, "type": typ, "status": status, "collided": collided,
            "nns": n, "progress": progress, "v_i": 3.0 if collided else None, "v_r": 10.0, "redraws": 0}


def _campaign_rows():
    return [
        # stationary: scenario A mean 3.0 (5, 1), scenario B mean 5.0 -> family 4.0
        _row("A", "stationary", False, 5.0), _row("A", "stationary", True, 1.0, 0.5),
        _row("B", "stationary", False, 5.0),
        # frontal: one scenario, mean 1.0 -> family 1.0
        _row("C", "frontal", True, 0.0), _row("C", "frontal", True, 2.0),
        # side: 4.0
        _row("E", "side", True, 3.0), _row("E", "side", False, 5.0),
        # vru: 0.5 (not one of NeuroNCAP's families)
        _row("F", "vru", True, 0.5),
        # control: progress only
        _row("D", "control", False, None, 0.8), _row("D", "control", False, None, 1.0),
    ]


def test_aggregation_means_runs_then_scenarios_then_families():
    agg = aggregate(_campaign_rows())
    assert agg["complete"]
    assert agg["by_scenario"]["A"]["nns"] == pytest.approx(3.0)
    assert agg["by_scenario"]["A"]["collision_rate"] == pytest.approx(0.5)
    assert agg["by_type"]["stationary"]["nns"] == pytest.approx(4.0)
    assert agg["by_type"]["stationary"]["collision_rate"] == pytest.approx(0.25)   # mean of 0.5 and 0
    assert agg["by_type"]["frontal"]["nns"] == pytest.approx(1.0)
    assert agg["by_type"]["control"]["nns"] is None
    assert agg["by_type"]["control"]["progress"] == pytest.approx(0.9)
    # NeuroNCAP's score: the mean of stationary, frontal and side; vru beside it
    assert agg["nns"] == pytest.approx((4.0 + 1.0 + 4.0) / 3)
    assert agg["nns_vru"] == pytest.approx(0.5)
    assert agg["nns_all"] == pytest.approx((4.0 + 1.0 + 4.0 + 0.5) / 4)
    assert agg["collision_rate"] == pytest.approx((0.25 + 1.0 + 0.5) / 3)
    assert agg["collision_rate_vru"] == pytest.approx(1.0)
    assert agg["collision_rate_all"] == pytest.approx((0.25 + 1.0 + 0.5 + 1.0) / 4)
    assert agg["runs"] == 10 and agg["errors"] == 0


def test_an_incomplete_campaign_has_no_scores_unless_partial_figures_are_asked_for():
    rows = _campaign_rows() + [_row("C", "frontal", None, None, None, status="error")]
    agg = aggregate(rows)
    assert not agg["complete"] and agg["errors"] == 1 and agg["runs"] == 10
    assert agg["nns"] is agg["nns_all"] is agg["collision_rate"] is agg["progress"] is None
    assert agg["by_type"]["stationary"]["nns"] is None and agg["by_scenario"]["A"]["nns"] is None
    assert not aggregate(_campaign_rows(), expected_runs=11)["complete"]      # a run still missing
    partial = aggregate(rows, allow_incomplete=True)
    # the error counts as a collision scoring 0: frontal (0 + 2 + 0) / 3
    assert partial["by_type"]["frontal"]["nns"] == pytest.approx(2.0 / 3)
    assert partial["by_type"]["frontal"]["collision_rate"] == pytest.approx(1.0)
    assert partial["by_type"]["frontal"]["errors"] == 1


def test_an_error_never_improves_a_score():
    base = aggregate(_campaign_rows())
    for i, row in enumerate(_campaign_rows()):
        rows = _campaign_rows()
        rows[i] = {**row, "status": "error", "collided": None, "nns": None, "progress": None}
        agg = aggregate(rows, allow_incomplete=True)
        for name in ("nns", "nns_all", "progress"):
            assert agg[name] <= base[name] + 1e-12, (i, name)
        for name in ("collision_rate", "collision_rate_all"):
            assert agg[name] >= base[name] - 1e-12, (i, name)


def test_seeds_are_stable_across_processes_and_distinct():
    a = derive_seed(0, "stationary-car-straight", 3)
    assert a == derive_seed(0, "stationary-car-straight", 3)
    assert len({derive_seed(0, "x", i) for i in range(50)}) == 50
    assert derive_seed(0, "x", 0) != derive_seed(1, "x", 0) != derive_seed(0, "y", 0)
    code = "from campaigns.jobs import derive_seed; print(derive_seed(0, 'stationary-car-straight', 3))"
    env = dict(os.environ, PYTHONHASHSEED="12345")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert int(out.stdout) == a


def test_plan_jobs_covers_every_run_in_file_order():
    c = parse_campaign("name: t\nruns_per_scenario: 3\nplanner: {name: expert}\nscenarios:\n"
                       "  - {id: b, type: control, world: straight, ego: {speed_mps: 5}}\n"
                       "  - {id: a, type: control, world: curve, ego: {speed_mps: 5}}\n", "t.yaml")
    jobs = plan_jobs(c)
    assert [(j.scenario_id, j.run_index) for j in jobs] == [("b", 0), ("b", 1), ("b", 2),
                                                            ("a", 0), ("a", 1), ("a", 2)]
    assert jobs[0].seed == derive_seed(0, "b", 0)


def test_summary_and_report_show_the_driving_score_and_its_components(tmp_path):
    import json

    from campaigns.metrics import DS_COMPONENTS, HEADLINE
    from campaigns.report import write_report
    from campaigns.store import ResultsStore

    rows = _campaign_rows()
    with ResultsStore(tmp_path) as store:
        for i, r in enumerate(rows):
            ds = 0.1 * (i + 1)
            store.record({**r, "run_index": i, "seed": i, "status": "ok", "driving_score": ds,
                          **dict.fromkeys(DS_COMPONENTS, ds)})
        store.set_meta("expected_runs", str(len(rows)))
        store.set_meta("planner", "expert")
    summary = write_report(tmp_path)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert {"driving_score", "driving_score_vru", "driving_score_all"} <= set(HEADLINE) <= set(on_disk)
    # scenario means: A (0.1, 0.2), B 0.3, C (0.4, 0.5), E (0.6, 0.7), F 0.8, D (0.9, 1.0)
    assert summary["by_type"]["stationary"]["driving_score"] == pytest.approx((0.15 + 0.3) / 2)
    assert summary["by_type"]["control"]["ds_ttc"] == pytest.approx(0.95)
    assert summary["driving_score"] == pytest.approx((0.225 + 0.45 + 0.65) / 3)
    assert summary["driving_score_vru"] == pytest.approx(0.8)
    md = (tmp_path / "report.md").read_text()
    assert "## Driving score and its components" in md
    assert "| family | DS | C | DAC | DDC | MP | EP | TTC | COMFORT | runs | errors |" in md
    assert "| control | 0.95 | 0.95 | 0.95 |" in md
    assert "| DS | DS all | DS control |" in md
