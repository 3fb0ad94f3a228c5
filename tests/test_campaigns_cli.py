"""`bridgead run` / `bridgead report` end to end on the smoke campaign: determinism across
worker counts, resume after a killed worker and after a killed campaign, refusal to mix
campaigns, reports."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from campaigns.store import TIMING_COLUMNS, read_rows

ROOT = Path(__file__).resolve().parents[1]
SMOKE = str(ROOT / "campaigns" / "smoke.yaml")


def _run(*args: str, check_rc: int | None = 0) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    proc = subprocess.run([sys.executable, "-m", "campaigns.cli", *args], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=600)
    if check_rc is not None:
        assert proc.returncode == check_rc, proc.stderr[-3000:]
    return proc


def _figures(out: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in read_rows(out)]


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("smoke1") / "out"
    _run("run", SMOKE, "--out", str(out), "--runs", "1", "--workers", "1")
    return out


def test_summary_report_and_plots(one_worker):
    s = json.loads((one_worker / "summary.json").read_text())
    for key in ("campaign", "planner", "controller", "safety", "runs", "errors", "complete", "nns",
                "collision_rate", "progress", "by_type", "by_scenario"):
        assert key in s
    assert s["campaign"] == "smoke" and s["planner"] == "expert" and s["complete"] and s["runs"] == 3
    assert set(s["by_type"]) == {"stationary", "frontal", "control"}
    assert s["by_type"]["control"]["nns"] is None
    assert 0.0 <= s["nns"] <= 5.0
    md = (one_worker / "report.md").read_text()
    assert "NNS stationary" in md and "smoke-frontal-car" in md
    for png in ("nns_by_family.png", "impact_speeds.png", "bev_smoke-stationary-car.png"):
        assert (one_worker / "plots" / png).stat().st_size > 1000
    assert len(list((one_worker / "trajectories").glob("*.npz"))) == 3


def test_resume_does_nothing_when_done_and_refuses_another_campaign(one_worker, tmp_path):
    proc = _run("run", SMOKE, "--out", str(one_worker), "--runs", "1", "--workers", "1")
    assert "3 already done, 0 to run" in proc.stderr
    other = _run("run", SMOKE, "--out", str(one_worker), "--planner", "no_action", check_rc=2)
    assert "different campaign" in other.stderr and "planner" in other.stderr
    changed = tmp_path / "changed.yaml"
    changed.write_text(Path(SMOKE).read_text().replace("seed: 7", "seed: 8"))
    other = _run("run", str(changed), "--out", str(one_worker), check_rc=2)
    assert "campaign_sha256" in other.stderr


def test_report_places_result_dirs_side_by_side(one_worker, tmp_path):
    nofix = tmp_path / "noaction"
    _run("run", SMOKE, "--out", str(nofix), "--runs", "1", "--workers", "0", "--planner", "no_action")
    s = json.loads((nofix / "summary.json").read_text())
    assert s["planner"] == "no_action" and s["nns"] == pytest.approx(0.0, abs=0.05)
    assert s["collision_rate"] == 1.0
    report = tmp_path / "cmp" / "compare.md"
    _run("report", str(one_worker), str(nofix), "--out", str(report))
    text = report.read_text()
    assert "expert (out)" in text and "no_action (noaction)" in text
    assert report.with_suffix(".nns.png").exists()


def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(p) for p in f.read().split()]
    except OSError:
        out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
        return [int(p) for p in out.stdout.split()]


def _is_worker(pid: int) -> bool:
    """A spawned worker (not multiprocessing's resource tracker, not a compiler)."""
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
    except OSError:
        return False
    return b"spawn_main" in cmd


def _rows_in(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        con = sqlite3.connect(db, timeout=5)
        try:
            return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            con.close()
    except sqlite3.OperationalError:
        return 0


def _start(out: Path, runs: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "campaigns.cli", "run", SMOKE, "--out", str(out),
                             "--workers", "2", "--runs", str(runs)], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait_for_rows(proc: subprocess.Popen, db: Path, n: int, timeout: float = 240) -> None:
    end = time.time() + timeout
    while _rows_in(db) < n:
        assert proc.poll() is None, "campaign ended before the kill"
        assert time.time() < end, "no rows appeared"
        time.sleep(0.2)


def test_two_workers_killed_worker_and_killed_campaign_give_the_one_worker_rows(one_worker, tmp_path):
    """Identical rows with 1 and 2 workers, also when a worker or the whole campaign is
    SIGKILLed mid-run and resumed: nothing lost, nothing duplicated."""
    reference = _figures(one_worker)
    assert len(reference) == 3 and all(r["status"] == "ok" for r in reference)
    out = tmp_path / "out"
    db = out / "results.sqlite"
    # 1. SIGKILL one worker mid-run: its run is run again, the campaign completes. With 6
    # runs on 2 workers both hold a run when the first row arrives.
    proc = _start(out, runs=2)
    _wait_for_rows(proc, db, 1)
    workers = [p for p in _children(proc.pid) if _is_worker(p)]
    assert workers, "no worker processes found"
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err[-3000:]
    assert "a worker died" in err
    rows = read_rows(out)
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)

    # 2. SIGKILL the whole campaign (parent and workers) mid-run, then resume.
    out2 = tmp_path / "out2"
    db2 = out2 / "results.sqlite"
    proc = _start(out2, runs=1)
    _wait_for_rows(proc, db2, 1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    done = _rows_in(db2)
    assert 1 <= done < 3
    again = _run("run", SMOKE, "--out", str(out2), "--workers", "2", "--runs", "1")
    assert f"{done} already done, {3 - done} to run" in again.stderr
    rows2 = read_rows(out2)
    assert len(rows2) == 3 and len({(r["scenario_id"], r["run_index"]) for r in rows2}) == 3
    # The per-run figures do not depend on what was killed when.
    assert [r for r in _figures(out) if r["run_index"] == 0] == reference
    assert _figures(out2) == reference


def test_report_of_an_incomplete_result_has_null_scores_unless_allowed(tmp_path):
    from campaigns.cli.main import main
    from campaigns.store import ResultsStore

    out = tmp_path / "partial"
    with ResultsStore(out) as store:
        store.bind({"campaign_sha256": "h", "campaign": "t", "planner": "expert", "controller": "mpc",
                    "safety": "none"})
        store.set_meta("expected_runs", "3")
        outcomes = [("ok", False, 5.0), ("ok", True, 2.0), ("error", None, None)]
        for i, (status, collided, nns) in enumerate(outcomes):
            store.record({"scenario_id": "s", "type": "frontal", "run_index": i, "seed": i, "status": status,
                          "collided": collided, "nns": nns, "progress": 1.0 if status == "ok" else None,
                          "error": "boom" if status == "error" else None})
    assert main(["report", str(out), "--out", str(tmp_path / "r.md")]) == 0
    from campaigns.report import summarize
    from campaigns.store import read_meta
    strict = summarize(read_rows(out), read_meta(out))
    assert not strict["complete"] and strict["nns"] is None and strict["collision_rate"] is None
    assert "–" in (tmp_path / "r.md").read_text()
    assert main(["report", str(out), "--out", str(tmp_path / "p.md"), "--allow-incomplete"]) == 0
    partial = summarize(read_rows(out), read_meta(out), allow_incomplete=True)
    assert partial["nns"] == pytest.approx((5.0 + 2.0 + 0.0) / 3)       # the error scores 0
    assert partial["partial_figures"]
