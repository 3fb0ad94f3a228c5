"""Users' own planners (`planner: {name: python, target, kwargs}`) driving campaigns through
`bridgead run` in subprocesses that find the user's module on PYTHONPATH; every way a target
can be wrong is exit code 2 before anything is written, naming the target; the `stop`
baseline brakes to a standstill."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from campaigns.planners import PLANNER_NAMES, build_planner, needs_images
from campaigns.store import read_rows

ROOT = Path(__file__).resolve().parents[1]

# The user's module: a planner that drives straight on at its current speed, and checks that
# the runner gives ground truth exactly when it says it is privileged.
USER_MODULE = textwrap.dedent('''
    import numpy as np

    from bridgead.interface import Plan


    class Probe:
        name = "probe"
        needs_images = False

        def __init__(self, privileged=False, speed_scale=1.0):
            self.privileged = privileged
            self.speed_scale = speed_scale
            self.plans = 0

        def reset(self):
            self.plans = 0

        def plan(self, observation):
            if (observation.ground_truth is not None) != self.privileged:
                raise AssertionError(f"privileged={self.privileged} but ground truth "
                                     f"{'given' if observation.ground_truth is not None else 'withheld'}")
            self.plans += 1
            v = self.speed_scale * observation.ego_state.speed
            t = 0.5 * np.arange(1, 7)
            return Plan(trajectory=np.stack([v * t, np.zeros(6)], axis=1))


    class NotAPlanner:
        name = "lazy"
        privileged = False

        def reset(self):
            pass
''')

CAMPAIGN = textwrap.dedent("""
    name: user-planner
    seed: 3
    runs_per_scenario: {runs}
    duration_s: {duration}
    planner: {planner}
    controller: {{name: mpc}}
    scenarios:
      - id: empty-road
        type: control
        world: straight
        ego: {{speed_mps: 10}}
""")


def _campaign(tmp_path: Path, planner: str, runs: int = 1, duration: float = 2.0) -> Path:
    path = tmp_path / "campaign.yaml"
    path.write_text(CAMPAIGN.format(planner=planner, runs=runs, duration=duration))
    return path


def _run(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    # Outside the working directory: PYTHONPATH alone makes it importable, as for a user.
    lib = tmp_path / "userlib"
    lib.mkdir(exist_ok=True)
    (lib / "user_planners.py").write_text(USER_MODULE)
    pythonpath = os.pathsep.join(p for p in (str(lib), os.environ.get("PYTHONPATH")) if p)
    env = dict(os.environ, PYTHONPATH=pythonpath, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return subprocess.run([sys.executable, "-m", "campaigns.cli", "run", *args], capture_output=True,
                          text=True, cwd=tmp_path, env=env, timeout=600)


@pytest.mark.parametrize("privileged,where", [(True, ["--workers", "1"]), (False, ["--workers", "0"]),
                                              (True, ["--ray"])], ids=["worker", "in-process", "ray"])
def test_a_user_planner_drives_a_campaign(tmp_path, privileged, where):
    """In a spawned worker, in process and on a local Ray cluster (each finding the module
    through PYTHONPATH); a privileged planner gets ground truth, another does not (Probe
    raises otherwise)."""
    if where == ["--ray"]:
        pytest.importorskip("ray")
    planner = (f'{{name: python, target: "user_planners:Probe", '
               f'kwargs: {{privileged: {str(privileged).lower()}, speed_scale: 1.0}}}}')
    out = tmp_path / "out"
    proc = _run(tmp_path, str(_campaign(tmp_path, planner, runs=2)), "--out", str(out), *where, "--no-report")
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = read_rows(out)
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows), [r.get("error") for r in rows]
    assert all(r["planner"] == "python" and not r["collided"] for r in rows)
    # It held its speed: progress close to no_action's.
    assert all(r["distance_m"] > 15.0 for r in rows)


@pytest.mark.parametrize("planner,expected", [
    ('{name: python, target: "no_such_user_module:Probe"}', "no_such_user_module:Probe"),
    ('{name: python, target: "user_planners:Missing"}', "user_planners:Missing"),
    ('{name: python, target: "user_planners:NotAPlanner"}', "user_planners:NotAPlanner"),
    ('{name: python, target: "user_planners:np"}', "user_planners:np"),
    ('{name: python, target: "user_planners:Probe", kwargs: {wings: 2}}', "user_planners:Probe"),
    ('{name: python, target: "user_planners.Probe"}', "user_planners.Probe"),
    ('{name: expert, target: "user_planners:Probe"}', "user_planners:Probe"),
    ('{name: expert, kwargs: {privileged: true}}', "kwargs"),
    ("{name: python}", "needs target"),
], ids=["missing-module", "missing-class", "not-a-planner", "not-a-class", "bad-kwargs", "no-colon",
        "target-on-expert", "kwargs-on-expert", "python-without-target"])
def test_a_bad_target_is_exit_2_before_anything_is_written(tmp_path, planner, expected):
    out = tmp_path / "out"
    proc = _run(tmp_path, str(_campaign(tmp_path, planner)), "--out", str(out))
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert expected in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_python_is_chosen_in_the_file_not_on_the_command_line(tmp_path):
    out = tmp_path / "out"
    proc = _run(tmp_path, str(_campaign(tmp_path, "{name: expert}")), "--out", str(out),
                "--planner", "python")
    assert proc.returncode == 2 and "needs target" in proc.stderr and not out.exists()


def test_stop_is_a_registered_baseline():
    assert "stop" in PLANNER_NAMES
    p = build_planner("stop")
    assert p.name == "stop" and not p.privileged and not needs_images(p)


def test_stop_brakes_to_a_standstill(tmp_path):
    out = tmp_path / "out"
    proc = _run(tmp_path, str(_campaign(tmp_path, "{name: expert}", duration=5.0)), "--out", str(out),
                "--planner", "stop", "--workers", "0", "--no-report")
    assert proc.returncode == 0, proc.stderr[-3000:]
    (row,) = read_rows(out)
    assert row["status"] == "ok" and row["planner"] == "stop" and not row["collided"]
    # From 10 m/s at 6 m/s^2: about 8 m (plus the tracker's lag), where no_action drives 50 m.
    assert row["distance_m"] < 16.0 and row["ref_distance_m"] > 45.0
    ego = np.load(out / "trajectories" / "empty-road__0000.npz")["ego"]   # (K, 4) t, x, y, yaw
    t, xy = ego[:, 0], ego[:, 1:3]
    last_second = t >= t[-1] - 1.0
    speed = np.linalg.norm(xy[last_second][-1] - xy[last_second][0]) / (t[-1] - t[last_second][0])
    assert speed < 0.2
