"""Training: schedule, streaming sampler, the two-stage trainer on real generated data
(finite, falling losses), exact resume after an interruption, the non-finite guard."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch
from pipeline_data import tiny_checkpoint, tiny_dataset, tiny_train_options

from bridgead.data import StreamSampler, read_scene
from bridgead.data.format import list_shards, write_scene
from bridgead.model.checkpoint import read_checkpoint
from bridgead.training import TrainingDiverged, train
from bridgead.training.checkpoint import stage1_path, state_path
from bridgead.training.schedule import lr_factor


def test_schedule_warms_up_linearly_then_anneals_to_the_floor():
    f = [lr_factor(s, 100, 10, 0.05) for s in range(100)]
    assert f[0] == pytest.approx(0.1) and f[9] == pytest.approx(1.0)
    assert np.all(np.diff(f[:10]) > 0)
    assert np.all(np.diff(f[10:]) <= 1e-12)
    assert f[-1] == pytest.approx(0.05, abs=2e-3)
    with pytest.raises(ValueError):
        lr_factor(0, 0, 0)


def test_stream_sampler_plays_consecutive_frames_and_resumes_exactly():
    lengths = [3, 5, 2, 4]
    sampler = StreamSampler(lengths, batch_size=2, seed=7)
    seen = {0: [], 1: []}
    dealt = []                                   # scenes in the order they were dealt
    for _ in range(20):
        for b, item in enumerate(sampler.next()):
            seen[b].append(item)
            if item.starts_scene:
                dealt.append(item.scene)
    for items in seen.values():
        for prev, cur in zip(items[:-1], items[1:], strict=True):
            if cur.starts_scene:
                assert cur.frame == 0 and prev.frame == lengths[prev.scene] - 1
            else:
                assert cur.scene == prev.scene and cur.frame == prev.frame + 1
    # Every scene is dealt once per epoch.
    assert sorted(dealt[:4]) == [0, 1, 2, 3] and sorted(dealt[4:8]) == [0, 1, 2, 3]
    # Resume: a sampler restored from a state dict continues identically.
    a = StreamSampler(lengths, 2, seed=7)
    for _ in range(9):
        a.next()
    b = StreamSampler(lengths, 2, seed=7)
    b.load_state_dict(a.state_dict())
    for _ in range(15):
        assert [vars(x) for x in a.next()] == [vars(x) for x in b.next()]
    with pytest.raises(ValueError, match="seed"):
        StreamSampler(lengths, 2, seed=8).load_state_dict(a.state_dict())


def _log(path):
    return [json.loads(line) for line in open(str(path) + ".log.jsonl")]


def test_two_stage_training_gives_finite_falling_losses_and_checkpoints():
    ckpt = tiny_checkpoint()
    log = _log(ckpt)
    s1 = [r for r in log if r["stage"] == 1 and not r.get("skipped")]
    s2 = [r for r in log if r["stage"] == 2 and not r.get("skipped")]
    assert len(s1) == 3 and len(s2) == 6
    for r in s1 + s2:
        assert all(np.isfinite(v) for k, v in r.items() if isinstance(v, float))
    # Stage 1 trains perception only; stage 2 adds motion and planning.
    assert all(r["plan"] == 0.0 and r["motion"] == 0.0 for r in s1)
    assert all(r["plan"] > 0.0 and r["motion"] > 0.0 for r in s2)
    assert s1[-1]["det_cls"] < s1[0]["det_cls"]
    assert np.mean([r["plan"] for r in s2[-2:]]) < np.mean([r["plan"] for r in s2[:2]])
    data = read_checkpoint(ckpt)
    assert data["meta"]["stage"] == 2 and not data["meta"]["partial"]
    assert data["config"]["name"] == "cpu"
    assert read_checkpoint(stage1_path(ckpt))["meta"]["stage"] == 1
    assert not state_path(ckpt).exists()          # a finished run leaves no resume state


def test_interrupted_training_resumes_to_identical_weights(tmp_path):
    data = tiny_dataset()
    init = stage1_path(tiny_checkpoint())
    full = tmp_path / "full.pt"
    train(tiny_train_options(data, full, init=init, stage2_steps=2, checkpoint_every=1))
    cut = tmp_path / "cut.pt"
    # time limit ~0: stops (with a saved state) at the first checkpoint, after one step.
    train(tiny_train_options(data, cut, init=init, stage2_steps=2, checkpoint_every=1, time_limit_s=1e-6))
    assert state_path(cut).exists()
    assert read_checkpoint(cut)["meta"]["partial"]
    # An option that defines the run must match to resume that state.
    with pytest.raises(ValueError, match="other options"):
        train(tiny_train_options(data, cut, init=init, stage2_steps=2, checkpoint_every=1, lr=5e-4))
    train(tiny_train_options(data, cut, init=init, stage2_steps=2, checkpoint_every=1))
    assert not state_path(cut).exists()
    a, b = read_checkpoint(full)["model"], read_checkpoint(cut)["model"]
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert [r["total"] for r in _log(full)] == [r["total"] for r in _log(cut)]


def test_non_finite_losses_are_skipped_then_training_stops(tmp_path):
    src = tiny_dataset()
    bad = tmp_path / "bad"
    bad.mkdir()
    shutil.copy(src / "dataset.json", bad / "dataset.json")
    for k, (path, meta) in enumerate(list_shards(src)):
        frames = read_scene(path)
        for f in frames:
            f.ego_future = np.full_like(f.ego_future, np.nan)       # poisoned targets
        write_scene(bad, k, frames, meta["scene"])
    init = stage1_path(tiny_checkpoint())
    with pytest.raises(TrainingDiverged, match="consecutive non-finite"):
        train(tiny_train_options(bad, tmp_path / "nan.pt", init=init, stage2_steps=5, max_nonfinite=2))
    log = _log(tmp_path / "nan.pt")
    assert [r.get("skipped") for r in log] == [True, True]


def _frame_with_future(speed: float, future: np.ndarray, valid: np.ndarray | None = None):
    frame = read_scene(list_shards(tiny_dataset())[0][0])[0]
    frame.speed = speed
    frame.ego_future = np.asarray(future, np.float64)
    frame.ego_future_valid = np.ones(len(future), bool) if valid is None else valid
    return frame


def test_plan_weights_grow_with_the_experts_departure_from_cruising():
    from bridgead.data.cruise import deviation_from_cruise
    from bridgead.training.weighting import plan_loss_weights

    t = 0.5 * np.arange(1, 7)
    cruise = _frame_with_future(10.0, np.stack([10.0 * t, 0 * t], -1))
    brake = _frame_with_future(10.0, np.stack([np.minimum(10.0 * t, 8.0), 0 * t], -1))
    swerve = _frame_with_future(10.0, np.stack([10.0 * t, -1.0 * t], -1))
    assert deviation_from_cruise(cruise) == pytest.approx(0.0, abs=1e-9)
    assert deviation_from_cruise(brake) == pytest.approx(np.mean(np.maximum(10.0 * t - 8.0, 0)))
    assert deviation_from_cruise(swerve) == pytest.approx(np.mean(t))
    w = plan_loss_weights([cruise, brake, swerve], gain=2.0, cap_m=4.0)
    assert w[0] == pytest.approx(1.0)
    assert w[1] == pytest.approx(1.0 + 2.0 * min(np.mean(np.maximum(10.0 * t - 8.0, 0)), 4.0))
    assert w[2] == pytest.approx(1.0 + 2.0 * np.mean(t))
    capped = plan_loss_weights([brake], gain=2.0, cap_m=1.0)
    assert capped[0] == pytest.approx(3.0)
    # Invalid waypoints do not count; no valid waypoint: weight 1.
    none_valid = _frame_with_future(10.0, np.zeros((6, 2)), np.zeros(6, bool))
    assert plan_loss_weights([none_valid], 2.0, 4.0)[0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="gain"):
        plan_loss_weights([cruise], gain=-1.0, cap_m=4.0)


def test_hard_example_weighting_reaches_the_planning_loss_and_defines_the_run(tmp_path):
    data = tiny_dataset()
    init = stage1_path(tiny_checkpoint())
    plain, hard = tmp_path / "plain.pt", tmp_path / "hard.pt"
    # Two streams: the weights form a weighted mean within the batch (one stream: no change).
    train(tiny_train_options(data, plain, init=init, stage2_steps=1, batch_size=2))
    train(tiny_train_options(data, hard, init=init, stage2_steps=1, batch_size=2, plan_hard_gain=2.0,
                             plan_hard_cap_m=4.0))
    (a,), (b,) = _log(plain), _log(hard)
    assert a["det"] == pytest.approx(b["det"])               # same frames, same weights elsewhere
    assert a["plan"] != pytest.approx(b["plan"])
    cut = tmp_path / "cut.pt"
    train(tiny_train_options(data, cut, init=init, stage2_steps=2, checkpoint_every=1, time_limit_s=1e-6,
                             plan_hard_gain=2.0))
    with pytest.raises(ValueError, match="other options"):
        train(tiny_train_options(data, cut, init=init, stage2_steps=2, checkpoint_every=1))


def test_several_data_directories_are_used_together(tmp_path):
    from bridgead.data.stream import SceneDataset
    from bridgead.training import TrainOptions

    data = tiny_dataset()
    other = tmp_path / "other"
    shutil.copytree(data, other)
    one, both = SceneDataset(data), SceneDataset([data, other])
    assert len(both) == 2 * len(one) and both.num_frames == 2 * one.num_frames
    assert both.paths[len(one):] == sorted(other.glob("scene_*.npz"))
    with pytest.raises(ValueError, match="twice"):
        SceneDataset([data, data])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FileNotFoundError, match="empty"):
        SceneDataset([data, empty])
    assert TrainOptions(data=data, out=tmp_path / "x.pt").data == (data,)
    train(tiny_train_options([data, other], tmp_path / "two.pt", init=stage1_path(tiny_checkpoint()),
                             stage2_steps=1))
    assert read_checkpoint(tmp_path / "two.pt")["meta"]["data"] == [str(data), str(other)]


def test_config_overrides_reach_the_saved_config_and_define_the_run(tmp_path):
    from bridgead.model.checkpoint import load_checkpoint
    from bridgead.training import TrainOptions
    from campaigns.cli.train import parse_overrides

    assert parse_overrides(["mot2plan=false", "agent_topk=5", "dropout=0.25", "name=x"]) == {
        "mot2plan": False, "agent_topk": 5, "dropout": 0.25, "name": "x"}
    with pytest.raises(ValueError, match="FIELD=VALUE"):
        parse_overrides(["agent_topk"])
    data = tiny_dataset()
    init = stage1_path(tiny_checkpoint())
    varied = tmp_path / "varied.pt"
    train(tiny_train_options(data, varied, init=init, stage2_steps=1,
                             config_overrides={"agent_topk": 5, "loss_weights.plan_cls": 2}))
    model, _ = load_checkpoint(varied, None, "cpu")
    assert model.config.agent_topk == 5
    assert model.config.loss_weights.plan_cls == 2.0 and model.config.loss_weights.plan_reg == 1.0
    assert read_checkpoint(varied)["heads"] is None                 # the trainer fits the paper's model
    cut = tmp_path / "cut.pt"
    train(tiny_train_options(data, cut, init=init, stage2_steps=2, checkpoint_every=1, time_limit_s=1e-6,
                             config_overrides={"agent_topk": 5}))
    with pytest.raises(ValueError, match="other options"):
        train(tiny_train_options(data, cut, init=init, stage2_steps=2, checkpoint_every=1))
    for bad, message in (({"backbone_block": "hinge"}, "backbone_block"),
                         ({"stage": 1}, "cannot be set"), ({"no_such_field": 1}, "cannot be set"),
                         ({"plan_clearance_score": True}, "cannot be set"),
                         ({"mot2plan": "yes"}, "of type bool"),
                         ({"agent_topk": 2.5}, "of type int"),
                         ({"loss_weights.nope": 1.0}, "does not exist"),
                         ({"loss_weights.plan_cls": -1.0}, "number >= 0"),
                         ({"loss_weights.plan_cls": True}, "number >= 0")):
        with pytest.raises(ValueError, match=message):
            TrainOptions(data=data, out=varied, config_overrides=bad)


def test_train_only_updates_the_named_parameters_and_nothing_else(tmp_path):
    data = tiny_dataset()
    init = stage1_path(tiny_checkpoint())
    out = tmp_path / "only.pt"
    train(tiny_train_options(data, out, init=init, stage2_steps=2, trainable=("planning.head.score",)))
    before, after = read_checkpoint(init)["model"], read_checkpoint(out)["model"]
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert changed and all(k.startswith("planning.head.score") for k in changed)
    # Frozen batch norms keep their running statistics.
    assert not any("running_mean" in k for k in changed)
    with pytest.raises(ValueError, match="matches no parameter"):
        train(tiny_train_options(data, tmp_path / "bad.pt", init=init, stage2_steps=1, trainable=("nope",)))
    with pytest.raises(ValueError, match="no trainable parameter reaches the loss"):
        train(tiny_train_options(data, tmp_path / "s1.pt", stage1_steps=1, stage2_steps=0,
                                 trainable=("planning.head.score",)))


def test_lr_scale_multiplies_the_learning_rate_of_the_named_parameters(tmp_path):
    from bridgead.training import TrainOptions
    from bridgead.training.trainer import build_model, param_groups
    from campaigns.cli.train import parse_lr_scales

    assert parse_lr_scales(["planning.head=10", "planning.head.score=0.5"]) == {
        "planning.head": 10.0, "planning.head.score": 0.5}
    for bad in ("planning", "=3", "planning=fast"):
        with pytest.raises(ValueError, match="PREFIX=FACTOR"):
            parse_lr_scales([bad])
    data = tiny_dataset()
    for bad in ({"planning": 0.0}, {"planning": -1.0}, {"": 2.0}):
        with pytest.raises(ValueError, match="lr-scale"):
            TrainOptions(data=data, out=tmp_path / "x.pt", lr_scales=bad)
    from bridgead.model.config import get_config
    model = build_model(get_config("cpu"))
    groups = param_groups(model, {"planning.head.score": 10.0})
    assert sorted(g["lr_scale"] for g in groups) == [1.0, 10.0]
    assert sum(len(g["params"]) for g in groups) == len(list(model.parameters()))
    with pytest.raises(ValueError, match="matches no trainable parameter"):
        param_groups(model, {"nope": 2.0})
    # One AdamW step moves a parameter by about lr (times its sign): ten times as far at 10x.
    init = stage1_path(tiny_checkpoint())
    moved = {}
    for factor in (1.0, 10.0):
        out = tmp_path / f"x{factor}.pt"
        train(tiny_train_options(data, out, init=init, stage2_steps=1,
                                 lr_scales={"planning.head.score": factor}))
        before, after = read_checkpoint(init)["model"], read_checkpoint(out)["model"]
        moved[factor] = {k: float((after[k] - before[k]).abs().max()) for k in before
                         if k.startswith(("planning.head.score", "planning.head.step"))}
    score = [k for k in moved[1.0] if k.startswith("planning.head.score")]
    other = [k for k in moved[1.0] if k.startswith("planning.head.step")]
    assert score and other
    for k in score:
        assert 5.0 < moved[10.0][k] / moved[1.0][k] < 15.0
    for k in other:
        assert moved[10.0][k] == pytest.approx(moved[1.0][k], rel=1e-3, abs=1e-9)
