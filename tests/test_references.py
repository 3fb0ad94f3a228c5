"""Reference rollouts (no_action, expert) and their cache (campaigns.references): the expert
reference's columns, the key's ingredients, cold = warm rows, the CLI's cache options."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from head_on import head_on_scenario

from campaigns.appearance import reference_identity
from campaigns.jobs import plan_jobs
from campaigns.references import (
    CACHE_ENV,
    ReferenceCache,
    code_version,
    default_cache_dir,
    reference_key,
    tracker_identity,
)
from campaigns.runner import RunOptions, draw_jitter, execute_run, simulate
from campaigns.schema import parse_campaign
from campaigns.store import TIMING_COLUMNS

HEAD_ON = """\
name: refs-head-on
seed: 3
runs_per_scenario: 1
duration_s: 6
planner: {name: constant_velocity}
controller: {name: mpc}
render: {width: 64, height: 32}
scenarios:
""" + head_on_scenario(jitter_s_m=3.0)


@pytest.fixture(scope="module")
def campaign():
    return parse_campaign(HEAD_ON, "refs.yaml")


def _comparable(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in TIMING_COLUMNS and not k.startswith("_")}


def test_the_suite_never_touches_the_users_cache():
    home_cache = Path.home() / ".cache" / "bridgead" / "references"
    assert os.environ[CACHE_ENV] and default_cache_dir() != home_cache
    assert RunOptions().reference_cache == str(default_cache_dir())


def test_cold_and_warm_cache_give_bitwise_the_same_rows_as_no_cache(campaign, tmp_path, monkeypatch):
    import campaigns.runner as runner

    calls = []
    real = runner.simulate
    def counted(*a, **k):
        calls.append(type(a[3]).__name__)      # the planner driven
        return real(*a, **k)

    monkeypatch.setattr(runner, "simulate", counted)
    job = plan_jobs(campaign)[0]
    fresh = execute_run(campaign, job, RunOptions(keep_trajectory=True, reference_cache=None))
    calls.clear()
    cold = execute_run(campaign, job, RunOptions(keep_trajectory=True, reference_cache=str(tmp_path)))
    assert calls == ["NoActionPlanner", "ConstantVelocityPlanner", "ExpertPlanner"]
    assert len(list(tmp_path.rglob("*.json"))) == 2
    calls.clear()
    warm = execute_run(campaign, job, RunOptions(keep_trajectory=True, reference_cache=str(tmp_path)))
    assert calls == ["ConstantVelocityPlanner"]                 # both references from the cache
    assert fresh["status"] == cold["status"] == warm["status"] == "ok", fresh["error"]
    assert _comparable(fresh) == _comparable(cold) == _comparable(warm)
    for name, arr in fresh["_trajectory"].items():               # the plots' payload too
        assert (arr == warm["_trajectory"][name]).all(), name


def test_no_action_as_the_planner_is_its_own_cached_reference(campaign, tmp_path):
    c = campaign.with_overrides(planner="no_action")
    job = plan_jobs(c)[0]
    rows = [execute_run(c, job, RunOptions(keep_trajectory=True, reference_cache=d))
            for d in (None, str(tmp_path), str(tmp_path))]
    assert rows[0]["collided"] and rows[0]["v_i"] == rows[0]["v_r"]
    assert _comparable(rows[0]) == _comparable(rows[1]) == _comparable(rows[2])


def test_the_expert_reference_columns(campaign):
    job = plan_jobs(campaign)[0]
    row = execute_run(campaign, job, RunOptions(keep_trajectory=False))
    assert row["status"] == "ok", row["error"]
    # constant_velocity keeps its speed into the oncoming car; the expert evades it and drives on.
    assert row["collided"] and row["expert_distance_m"] > 0
    assert row["progress"] == pytest.approx(row["distance_m"] / row["expert_distance_m"])
    assert row["ref_distance_m"] == pytest.approx(row["distance_m"], rel=0.05)   # no_action's: kept
    expert = execute_run(campaign.with_overrides(planner="expert"), job, RunOptions(keep_trajectory=False))
    assert not expert["collided"] and expert["progress"] == 1.0   # the expert is its own progress reference


def test_the_expert_reference_reaches_only_as_far_as_the_run(campaign, tmp_path, monkeypatch):
    """It drives to the first control step at or after the run's end; a longer cached one
    serves (and gives bitwise the same row), a shorter one is simulated again; the plain
    expert under test is its own reference and simulates none."""
    import campaigns.runner as runner
    from campaigns.runner import expert_reference_steps, reference_rollout

    seen = []
    real = runner.simulate
    def counted(*a, **k):
        seen.append((type(a[3]).__name__, k.get("n_steps")))
        return real(*a, **k)

    monkeypatch.setattr(runner, "simulate", counted)
    job = plan_jobs(campaign)[0]
    sc = campaign.scenario(job.scenario_id)
    fresh = execute_run(campaign, job, RunOptions(reference_cache=None))
    assert fresh["collided"], fresh["error"]                     # constant_velocity: into the oncoming car
    (_, n_run), (_, n_expert) = seen[1], seen[2]
    steps_run = int(round(fresh["sim_time_s"] / 0.002))
    assert n_run is None and n_expert == -(-steps_run // 25) * 25 and n_expert >= steps_run
    # A cached expert rollout that went further serves the shorter run unchanged.
    draw = draw_jitter(sc, job.seed, fresh["redraws"])
    cache_dir = tmp_path / "c"
    from campaigns.references import ReferenceCache
    long = reference_rollout("expert", campaign, sc, job.seed, draw, time.perf_counter() + 600,
                             ReferenceCache(cache_dir), until_steps=n_expert + 500)
    assert long.steps == n_expert + 500
    seen.clear()
    warm = execute_run(campaign, job, RunOptions(reference_cache=str(cache_dir)))
    assert [p for p, _ in seen] == ["NoActionPlanner", "ConstantVelocityPlanner"]
    assert _comparable(warm) == _comparable(fresh)
    # One that stopped short of the run is simulated again (and replaced).
    short_dir = tmp_path / "short"
    reference_rollout("expert", campaign, sc, job.seed, draw, time.perf_counter() + 600,
                      ReferenceCache(short_dir), until_steps=50)
    seen.clear()
    again = execute_run(campaign, job, RunOptions(reference_cache=str(short_dir)))
    assert seen[-1] == ("ExpertPlanner", n_expert) and _comparable(again) == _comparable(fresh)
    # The plain expert under test: its own run is the reference.
    seen.clear()
    expert = execute_run(campaign.with_overrides(planner="expert"), job, RunOptions(reference_cache=None))
    assert [p for p, _ in seen] == ["NoActionPlanner", "ExpertPlanner"] and expert["progress"] == 1.0
    # ... and, with a cache, it is stored as the draw's expert reference: a planner whose run
    # ends no later reads it instead of simulating the expert again, with the same row.
    shared = tmp_path / "shared"
    execute_run(campaign.with_overrides(planner="expert"), job, RunOptions(reference_cache=str(shared)))
    seen.clear()
    reused = execute_run(campaign, job, RunOptions(reference_cache=str(shared)))
    assert [p for p, _ in seen] == ["ConstantVelocityPlanner"] and _comparable(reused) == _comparable(fresh)
    assert expert_reference_steps(runner.SimResult(steps=26, ctrl_every=25)) == 50
    assert expert_reference_steps(runner.SimResult(steps=50, ctrl_every=25)) == 50


def test_an_expert_reference_that_collided_holds_its_distance():
    import numpy as np

    from campaigns.runner import SimResult, _expert_distance
    exp = SimResult(times=np.array([0.0, 1.0, 2.0]), s_route=np.array([5.0, 15.0, 20.0]), collided=True)
    assert _expert_distance(exp, 1.5) == pytest.approx(12.5)
    assert _expert_distance(exp, 9.0) == pytest.approx(15.0)   # held after its collision at t = 2


def test_the_render_size_changes_neither_references_nor_their_key(campaign):
    """No key ingredient for it: the cameras do not touch the physics and the references
    take no images."""
    sc = campaign.scenarios[0]
    job = plan_jobs(campaign)[0]
    big = campaign.model_copy(update={"render": campaign.render.model_copy(update={"width": 704,
                                                                                   "height": 256})})
    from campaigns.planners.simple import NoActionPlanner
    a = simulate(campaign, sc, draw_jitter(sc, job.seed, 0), NoActionPlanner(), time.perf_counter() + 600)
    b = simulate(big, sc, draw_jitter(sc, job.seed, 0), NoActionPlanner(), time.perf_counter() + 600)
    assert a.ego_xy == b.ego_xy and (a.s_route == b.s_route).all()
    assert a.collision.impact_speed == b.collision.impact_speed


def test_the_cache_key_changes_with_each_ingredient(campaign, tmp_path):
    sc = campaign.scenarios[0]
    cfg_a, cfg_b, cfg_a2 = tmp_path / "a.yaml", tmp_path / "b.yaml", tmp_path / "a2.yaml"
    cfg_a.write_text("q_lat: 1.0\n")
    cfg_b.write_text("q_lat: 2.0\n")
    cfg_a2.write_text("q_lat: 1.0\n")
    moved_actor = sc.actors[0].model_copy(update={"waypoints": [(0, 71, 0), (10, -10, 0)]})
    moved = sc.model_copy(update={"actors": [moved_actor]})
    base = dict(kind="no_action", end_rule="threat", scenario=sc, seed=1, attempt=0, duration_s=6.0,
                extension_cap_s=6.0, tracker=tracker_identity("mpc", None))
    variants = {"kind": dict(kind="expert"), "end_rule": dict(end_rule="steps"),
                "scenario": dict(scenario=moved), "seed": dict(seed=2), "attempt": dict(attempt=1),
                "duration": dict(duration_s=7.0), "extension": dict(extension_cap_s=5.0),
                "tracker": dict(tracker=tracker_identity("stanley", None)),
                "tracker config": dict(tracker=tracker_identity("mpc", str(cfg_a)))}
    cache = ReferenceCache(tmp_path / "c")
    paths = {"base": cache.path(reference_key(**base))}
    for name, change in variants.items():
        paths[name] = cache.path(reference_key(**{**base, **change}))
    assert len(set(paths.values())) == len(paths), paths
    # A tuned YAML counts by its content, not its path.
    other = cache.path(reference_key(**{**base, "tracker": tracker_identity("mpc", str(cfg_b))}))
    same = cache.path(reference_key(**{**base, "tracker": tracker_identity("mpc", str(cfg_a2))}))
    assert other != paths["tracker config"] and same == paths["tracker config"]
    assert cache.path(reference_key(**base)) == paths["base"]             # deterministic


def test_the_code_version_follows_the_world_and_physics_sources(tmp_path, monkeypatch):
    import campaigns.references as refs

    root = tmp_path / "repo"
    for f in refs._CODE_FILES:
        (root / f).parent.mkdir(parents=True, exist_ok=True)
        (root / f).write_text(f"# {f}\n")
    for d in refs._CODE_DIRS:
        (root / d / "configs").mkdir(parents=True)
        (root / d / "physics.py").write_text("g = 9.81\n")
        (root / d / "configs" / "mpc.yaml").write_text("q: 1\n")
    monkeypatch.setattr(refs, "_ROOT", root)
    versions = []
    for edit in (None, "worlds/physics.py", "controllers/configs/mpc.yaml", "campaigns/planners/expert.py",
                 "campaigns/loop.py"):
        if edit is not None:
            (root / edit).write_text((root / edit).read_text() + "# changed\n")
        monkeypatch.setattr(refs, "_CODE_VERSION", None)
        versions.append(code_version())
    assert len(set(versions)) == len(versions)


def test_a_corrupt_entry_is_a_miss_and_is_replaced(campaign, tmp_path):
    job = plan_jobs(campaign)[0]
    first = execute_run(campaign, job, RunOptions(keep_trajectory=False, reference_cache=str(tmp_path)))
    for p in tmp_path.rglob("*.json"):
        p.write_text(p.read_text()[: len(p.read_text()) // 2])          # a torn write from elsewhere
    again = execute_run(campaign, job, RunOptions(keep_trajectory=False, reference_cache=str(tmp_path)))
    assert _comparable(first) == _comparable(again)
    sc = campaign.scenarios[0]
    key = reference_key("no_action", "threat", sc, job.seed, 0, 6.0, 6.0, tracker_identity("mpc", None),
                        appearance=reference_identity(campaign, sc))
    assert ReferenceCache(tmp_path).get(key) is not None                 # rewritten whole


def test_run_cli_cache_options(campaign, tmp_path):
    from campaigns.campaign_run import BadInput, RunRequest, run_campaign

    path = tmp_path / "refs.yaml"
    path.write_text(HEAD_ON.replace("constant_velocity", "no_action"))
    cache = tmp_path / "cache"
    code = run_campaign(RunRequest(campaign=str(path), out=str(tmp_path / "a"), workers=0, no_report=True,
                                   reference_cache=str(cache)))
    assert code == 0 and len(list(cache.rglob("*.json"))) == 2
    code = run_campaign(RunRequest(campaign=str(path), out=str(tmp_path / "b"), workers=0, no_report=True,
                                   no_reference_cache=True))
    assert code == 0 and len(list(cache.rglob("*.json"))) == 2
    (tmp_path / "file").write_text("")
    with pytest.raises(BadInput, match="not a directory"):
        run_campaign(RunRequest(campaign=str(path), out=str(tmp_path / "c"),
                                reference_cache=str(tmp_path / "file")))


def test_a_cache_that_cannot_be_written_costs_the_run_nothing(campaign, tmp_path):
    blocked = tmp_path / "not_a_dir"
    blocked.write_text("")
    job = plan_jobs(campaign)[0]
    with pytest.warns(UserWarning, match="reference cache: not stored"):
        row = execute_run(campaign, job, RunOptions(keep_trajectory=False, reference_cache=str(blocked)))
    assert row["status"] == "ok", row["error"]


def test_the_expert_reference_measures_its_distance_alone_and_bitwise(campaign):
    """The expert's reference rollout records stations and times only (its per-step
    measurements skipped): they, its length and its collision are bitwise those of the
    same rollout measured in full; the run's other figures stay at their defaults."""
    from campaigns.planners.expert import ExpertPlanner
    from campaigns.runner import reference_rollout

    job = plan_jobs(campaign)[0]
    sc = campaign.scenario(job.scenario_id)
    draw = draw_jitter(sc, job.seed, 0)
    deadline = time.perf_counter() + 600
    ref = reference_rollout("expert", campaign, sc, job.seed, draw, deadline, None, until_steps=2000)
    full = simulate(campaign, sc, draw, ExpertPlanner(), deadline, end_rule="steps", n_steps=2000,
                    run_seed=job.seed)
    assert ref.measured == "distance" and full.measured == "run"
    assert (ref.times == full.times).all() and (ref.s_route == full.s_route).all()
    assert (ref.steps, ref.collided, ref.sim_time) == (full.steps, full.collided, full.sim_time)
    assert full.ego_xy and full.comfort and not ref.ego_xy and not ref.comfort
    with pytest.raises(ValueError, match="measure must be one of"):
        simulate(campaign, sc, draw, ExpertPlanner(), deadline, measure="everything")
