"""`bridgead train-speed-head`: cached inputs of a frozen model, the heads' fit, the checkpoint, refusals."""

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from pipeline_data import tiny_checkpoint, tiny_dataset

from bridgead.heads.loading import load_model_with_heads
from bridgead.model.checkpoint import read_checkpoint
from bridgead.training.speed_head import (
    INPUT_KEYS,
    MAP_KEYS,
    TRACK_KEYS,
    SpeedHeadOptions,
    collect,
    train_speed_head,
)
from campaigns.cli.main import main as cli_main


@pytest.fixture(scope="module")
def pipeline():
    return tiny_dataset(), tiny_checkpoint()


def _options(pipeline, tmp_path: Path, **changes) -> SpeedHeadOptions:
    data, ckpt = pipeline
    base = dict(data=(data,), checkpoint=ckpt, out=tmp_path / "speed.pt", cache=tmp_path / "cache",
                steps=30, batch_size=8, lr=3e-3, workers=1, threads=1)
    base.update(changes)
    return SpeedHeadOptions(**base)


def _first_frame_through(model, pipeline) -> dict:
    """The model's outputs for the first frame of the first scene, from a reset memory."""
    from bridgead.data.batching import frames_to_batch
    from bridgead.data.stream import SceneDataset

    cfg = model.config
    frame = SceneDataset(pipeline[0]).scene(0)[0]
    model.reset_memory()
    with torch.no_grad():
        return model(**frames_to_batch([frame], (cfg.image_width, cfg.image_height), cfg.ego_status_dim,
                                       "cpu")[0])


def test_the_heads_are_fitted_on_the_frozen_model_and_the_rest_is_unchanged(pipeline, tmp_path):
    data, ckpt = pipeline
    opts = _options(pipeline, tmp_path)                      # the default --target gate
    before = ckpt.read_bytes()
    summary = train_speed_head(opts, progress=False)
    assert ckpt.read_bytes() == before                                       # the input is never modified
    assert summary["frames"] == 12 and summary["loss_end"] < summary["loss_start"]
    assert [(f["head"], f["target"]) for f in summary["fits"]] == [("speed", "speed"), ("gate", "gate")]
    assert all(np.isfinite([f["loss_start"], f["loss_end"]]).all() for f in summary["fits"])
    model, meta = load_model_with_heads(opts.out)
    assert model.heads.config.names == ("speed", "gate") and not model.heads.config.track_velocity
    assert meta["speed_head"]["checkpoint_sha256"] == summary["checkpoint_sha256"]
    written, frozen = read_checkpoint(opts.out), read_checkpoint(ckpt)
    assert written["version"] == 2 and frozen["heads"] is None
    assert written["model"].keys() == frozen["model"].keys()
    assert all(torch.equal(v, frozen["model"][k]) for k, v in written["model"].items())
    out = _first_frame_through(model, pipeline)
    assert torch.isfinite(out["plan"]).all()
    assert bool((out["plan_progress"] <= out["plan_progress_speed"] + 1e-5).all())
    # Same seed, same cache: the same heads (and the cache was reused, not recomputed).
    cached = sorted((opts.cache).rglob("*.npz"))
    assert len(cached) == 2
    stamps = [p.stat().st_mtime_ns for p in cached]
    again = train_speed_head(_options(pipeline, tmp_path, out=tmp_path / "again.pt"), progress=False)
    assert [p.stat().st_mtime_ns for p in cached] == stamps
    assert again["loss_end"] == summary["loss_end"]
    a = written["heads"]["state"]
    b = read_checkpoint(tmp_path / "again.pt")["heads"]["state"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    # Refitting a model that has heads already starts from fresh heads: the same result.
    refit = train_speed_head(_options(pipeline, tmp_path, checkpoint=opts.out, out=tmp_path / "refit.pt"),
                             progress=False)
    c = read_checkpoint(tmp_path / "refit.pt")["heads"]["state"]
    assert refit["loss_end"] == summary["loss_end"]
    assert all(torch.equal(a[k], c[k]) for k in a)


def test_cached_inputs_are_what_the_model_gives_its_own_head(pipeline, tmp_path):
    """The cache holds, frame by frame, exactly what a model with the head feeds it."""
    arrays, _ = collect(_options(pipeline, tmp_path), progress=False)
    opts = _options(pipeline, tmp_path, target="speed", steps=2)
    train_speed_head(opts, progress=False)
    model, _ = load_model_with_heads(opts.out)
    assert model.heads.config.names == ("speed",)
    seen = {}
    model.heads.speed.register_forward_hook(lambda _m, args, _o: seen.update(vars(args[0])))
    _first_frame_through(model, pipeline)
    for key in INPUT_KEYS:
        assert np.allclose(seen[key][0].numpy(), arrays[key][0], atol=1e-5), key


def test_a_damaged_cache_file_is_recomputed_with_a_warning(pipeline, tmp_path):
    opts = _options(pipeline, tmp_path)
    first, _ = collect(opts, progress=False)
    victim = sorted(opts.cache.rglob("*.npz"))[0]
    victim.write_bytes(b"not an npz")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        again, _ = collect(opts, progress=False)
    assert any("recomputing" in str(w.message) for w in caught)
    assert all(np.array_equal(first[k], again[k]) for k in first)


def test_bad_options_are_refused_before_anything_is_written(pipeline, tmp_path, capsys):
    data, ckpt = pipeline
    with pytest.raises(ValueError, match="input checkpoint"):
        _options(pipeline, tmp_path, out=ckpt).validate()
    with pytest.raises(ValueError, match="steps"):
        _options(pipeline, tmp_path, steps=0).validate()
    with pytest.raises(ValueError, match="target must be one of speed, gate, swerve"):
        _options(pipeline, tmp_path, target="oracle").validate()
    with pytest.raises(ValueError, match="keep margin nan must be a finite number"):
        _options(pipeline, tmp_path, target="swerve", keep_margin=float("nan")).validate()
    with pytest.raises(ValueError, match="is for --target swerve"):
        _options(pipeline, tmp_path, keep_margin=1.0).validate()
    rc = cli_main(["train-speed-head", "--data", str(data), "--checkpoint", str(tmp_path / "nope.pt"),
                   "--out", str(tmp_path / "o.pt")])
    assert rc == 2 and "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "o.pt").exists() and not (tmp_path / "o.pt.speed-cache").exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    rc = cli_main(["train-speed-head", "--data", str(empty), "--checkpoint", str(ckpt),
                   "--out", str(tmp_path / "o.pt")])
    assert rc == 2 and "no intact scene shards" in capsys.readouterr().err
    assert not (tmp_path / "o.pt").exists()


def test_the_command_writes_the_checkpoint_and_a_json_summary(pipeline, tmp_path, capsys):
    data, ckpt = pipeline
    rc = cli_main(["train-speed-head", "--data", str(data), "--checkpoint", str(ckpt), "--out",
                   str(tmp_path / "cli.pt"), "--steps", "5", "--batch-size", "4", "--workers", "1",
                   "--threads", "1", "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["steps"] == 5 and Path(summary["out"]).exists() and summary["target"] == "gate"
    assert (tmp_path / "cli.pt.speed-cache").is_dir()


def test_capped_targets_are_at_most_the_experts_distance_on_generated_scenes(pipeline, tmp_path):
    """On real generated scenes the capped target never exceeds the expert's distance and
    never decreases; the expert target is the expert's distance."""
    from bridgead.heads.path_frame import arc_lengths

    arrays, _ = collect(_options(pipeline, tmp_path), progress=False)
    want = arc_lengths(torch.as_tensor(arrays["ego_future"])).numpy()
    assert np.allclose(arrays["target_expert"], want, atol=1e-4)
    assert np.all(arrays["target_capped"] <= arrays["target_expert"] + 1e-4)
    assert np.all(np.diff(arrays["target_capped"], axis=1) >= -1e-4)


def test_a_cache_file_written_before_an_input_was_added_is_recomputed(pipeline, tmp_path):
    opts = _options(pipeline, tmp_path)
    first, _ = collect(opts, progress=False)
    victim = sorted(opts.cache.rglob("*.npz"))[0]
    with np.load(victim) as data:
        old = {k: data[k] for k in data.files if k != "agent_size"}
    np.savez(victim.with_suffix(""), **old)                    # np.savez adds the .npz back
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        again, _ = collect(opts, progress=False)
    assert any("without agent_size" in str(w.message) for w in caught)
    assert np.array_equal(again["agent_size"], first["agent_size"])


def test_with_track_velocity_the_heads_read_the_tracked_velocities(pipeline, tmp_path):
    opts = _options(pipeline, tmp_path, track_velocity=True)
    summary = train_speed_head(opts, progress=False)
    assert summary["track_velocity"] and summary["loss_end"] < summary["loss_start"]
    model, _ = load_model_with_heads(opts.out)
    assert model.heads.config.track_velocity and model.heads.displacement is not None
    # The displacement velocities derived from the cache and the shards' poses are those the
    # model computes for its heads when it plays the scene.
    arrays, _ = collect(opts, progress=False)
    from bridgead.data.batching import frames_to_batch
    from bridgead.data.stream import SceneDataset

    seen = []
    model.heads.speed.register_forward_hook(lambda _m, args, _o: seen.append(vars(args[0])))
    cfg = model.config
    model.reset_memory()
    with torch.no_grad():
        for frame in SceneDataset(pipeline[0]).scene(0):
            size = (cfg.image_width, cfg.image_height)
            inputs, _ = frames_to_batch([frame], size, cfg.ego_status_dim, "cpu")
            model(**inputs)
    assert not seen[0]["agent_tracked"].any() and arrays["agent_tracked"][0].sum() == 0   # first frame
    for i, kwargs in enumerate(seen):
        for key in TRACK_KEYS:
            assert np.allclose(kwargs[key][0].numpy(), arrays[key][i], atol=1e-5), (i, key)


def test_target_swerve_fits_only_the_swerve_head_beside_the_checkpoint_s_heads(pipeline, tmp_path):
    first = _options(pipeline, tmp_path, target="gate", track_velocity=True)
    train_speed_head(first, progress=False)
    opts = _options(pipeline, tmp_path, checkpoint=first.out, out=tmp_path / "swerve.pt", target="swerve",
                    keep_margin=0.5)
    summary = train_speed_head(opts, progress=False)
    assert [(f["head"], f["target"]) for f in summary["fits"]] == [("swerve", "swerve")]
    assert summary["keep_margin"] == 0.5
    assert summary["track_velocity"]                       # what the checkpoint's heads read
    assert summary["loss_end"] < summary["loss_start"]
    model, _ = load_model_with_heads(opts.out)
    heads = model.heads.config
    assert heads.names == ("speed", "gate", "swerve") and heads.track_velocity
    assert heads.swerve_keep_margin == model.heads.keep_margin == 0.5
    base = read_checkpoint(first.out)
    written = read_checkpoint(opts.out)
    assert all(torch.equal(v, base["model"][k]) for k, v in written["model"].items())
    for key, value in written["heads"]["state"].items():          # the gate and speed heads are kept
        if not key.startswith("swerve."):
            assert torch.equal(value, base["heads"]["state"][key]), key
    # The cached map inputs are what the model gives its swerve head.
    arrays, _ = collect(opts, progress=False)
    seen = {}
    model.heads.swerve.register_forward_hook(lambda _m, args, _o: seen.update(vars(args[0])))
    out = _first_frame_through(model, pipeline)
    for key in MAP_KEYS:
        assert np.allclose(seen[key][0].numpy(), arrays[key][0], atol=1e-5), key
    assert torch.isfinite(out["plan"]).all() and out["plan_lateral_offset"].shape == (1,)
    # A checkpoint without speed heads is refused before any work.
    with pytest.raises(ValueError, match="has none"):
        train_speed_head(_options(pipeline, tmp_path, target="swerve", out=tmp_path / "no.pt"),
                         progress=False)
    assert not (tmp_path / "no.pt").exists()
