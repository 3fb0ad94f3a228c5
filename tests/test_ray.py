"""`--ray`: a small campaign on a local Ray cluster (2 CPUs) gives the same per-run results
as the local path, resumes like it, survives a worker that dies mid-run without losing
or double-counting the run, and an unreachable cluster address fails fast."""

from __future__ import annotations

import os
import socket
import sys
import textwrap
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from campaigns.executors import run_local  # noqa: E402
from campaigns.hooks import RunHooks  # noqa: E402
from campaigns.jobs import plan_jobs  # noqa: E402
from campaigns.ray_executor import RayUnavailable, check_address, run_ray  # noqa: E402
from campaigns.runner import RunOptions  # noqa: E402
from campaigns.schema import load_campaign  # noqa: E402
from campaigns.store import ResultsStore, read_rows  # noqa: E402

CAMPAIGN = textwrap.dedent("""
    name: ray-test
    seed: 11
    runs_per_scenario: 2
    duration_s: 3
    planner: {name: constant_velocity}
    controller: {name: mpc}
    scenarios:
      - id: parked
        type: stationary
        world: straight
        ego: {speed_mps: 12}
        actors:
          - kind: car
            target: true
            waypoints: [[0.0, 30.0, 0.0]]
            jitter: {s_m: 3.0, l_m: 0.3}
      - id: empty-road
        type: control
        world: straight
        ego: {speed_mps: 10}
        duration_s: 2
""")

# Figures that measure the machine, not the run.
TIMING = {"wall_s", "ref_wall_s", "finished_at", "planner_ms_mean", "planner_ms_max", "controller_ms_mean",
          "controller_ms_max", "render_ms_mean"}


def results(out: Path) -> dict[tuple[str, int], dict]:
    return {(r["scenario_id"], r["run_index"]): {k: v for k, v in r.items() if k not in TIMING}
            for r in read_rows(out)}


class DieOnceHooks(RunHooks):
    """Kills its worker process the first time the marked run starts (a crashed worker)."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def on_start(self, world, scenario, job) -> None:
        if not os.path.exists(self.marker):
            Path(self.marker).write_text(str(os.getpid()))
            os._exit(1)


class DieOnceFactory:
    def __init__(self, marker: str, target: tuple[str, int]) -> None:
        self.marker, self.target = marker, target

    def __call__(self, job):
        return DieOnceHooks(self.marker) if (job.scenario_id, job.run_index) == self.target else None


def test_unreachable_address_fails_fast(tmp_path):
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    campaign = _campaign(tmp_path)
    start = time.monotonic()
    with ResultsStore(tmp_path / "out") as store, pytest.raises(RayUnavailable, match="unreachable"):
        run_ray(plan_jobs(campaign), campaign, RunOptions(), store, address=f"127.0.0.1:{port}")
    assert time.monotonic() - start < 10
    assert not ray.is_initialized()
    with pytest.raises(RayUnavailable, match="not a number"):
        check_address("localhost:abc")


def _campaign(tmp_path: Path):
    path = tmp_path / "campaign.yaml"
    path.write_text(CAMPAIGN)
    return load_campaign(path)


@pytest.fixture(scope="module")
def cluster():
    from ray import cloudpickle  # Ray's own copy pickles the tasks' arguments
    cloudpickle.register_pickle_by_value(sys.modules[__name__])   # the test's hooks travel to workers
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}})
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def local_results(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("local")
    campaign = _campaign(tmp)
    with ResultsStore(tmp / "out") as store:
        run_local(plan_jobs(campaign), campaign, RunOptions(), store, workers=0)
    return results(tmp / "out")


def test_ray_results_equal_the_local_path_and_resume(cluster, local_results, tmp_path):
    campaign = _campaign(tmp_path)
    jobs = plan_jobs(campaign)
    seen = []
    with ResultsStore(tmp_path / "out") as store:
        assert run_ray(jobs[:2], campaign, RunOptions(), store, on_row=seen.append) == 2
        # an interrupted campaign resumes with what is missing only
        pending = store.pending(jobs)
        assert len(pending) == len(jobs) - 2
        assert run_ray(pending, campaign, RunOptions(), store) == len(pending)
        assert store.pending(jobs) == []
    assert len(seen) == 2
    ray_results = results(tmp_path / "out")
    assert set(ray_results) == set(local_results) and len(ray_results) == 4
    for key, row in local_results.items():
        assert row["status"] == "ok", row["error"]
        assert ray_results[key] == row, key
    assert ray.is_initialized()   # a cluster this process joined before is left running


def test_a_dying_worker_is_retried_and_its_run_counted_once(cluster, local_results, tmp_path):
    campaign = _campaign(tmp_path)
    jobs = plan_jobs(campaign)
    marker = tmp_path / "died.txt"
    options = RunOptions(hooks_factory=DieOnceFactory(str(marker), ("parked", 1)))
    with ResultsStore(tmp_path / "out") as store:
        assert run_ray(jobs, campaign, options, store) == len(jobs)
    rows = read_rows(tmp_path / "out")
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    assert marker.exists()                      # a worker really died
    assert len(rows) == len(jobs)               # one row per run, none lost, none twice
    got = results(tmp_path / "out")
    assert got[("parked", 1)] == local_results[("parked", 1)]


def test_every_try_dying_is_an_error_row(cluster, tmp_path):
    campaign = _campaign(tmp_path)
    job = plan_jobs(campaign)[0]

    class Always(DieOnceFactory):
        def __call__(self, j):
            Path(self.marker).unlink(missing_ok=True)
            return DieOnceHooks(self.marker)

    with ResultsStore(tmp_path / "out") as store:
        run_ray([job], campaign, RunOptions(hooks_factory=Always(str(tmp_path / "m"), ("", 0))), store,
                max_retries=1)
    (row,) = read_rows(tmp_path / "out")
    assert row["status"] == "error" and "WorkerDied" in row["error"] and "2 times" in row["error"]


def test_cli_refuses_an_unreachable_cluster_before_writing_anything(tmp_path):
    import subprocess
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    out = tmp_path / "out"
    root = Path(__file__).resolve().parents[1]
    smoke = str(root / "campaigns" / "smoke.yaml")
    proc = subprocess.run([sys.executable, "-m", "campaigns.cli", "run", smoke, "--out", str(out),
                           "--ray", f"127.0.0.1:{port}"],
                          capture_output=True, text=True, cwd=root, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "unreachable" in proc.stderr
    assert not out.exists()
