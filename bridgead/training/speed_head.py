"""Fit the plan-refinement heads (bridgead.heads: speed, gate, swerve) on a frozen model's outputs.

The heads read only detached outputs of the model, so they are trained after it, as a
third stage: the frozen model plays every scene once, as in open-loop
evaluation (batch 1, memory reset at each scene start), the head's inputs and the
expert's future are cached per scene, and the head is then fitted on random minibatches
of cached frames, many passes over them. Measured on this 2-core machine: one forward of
the whole model per frame runs at about 15 frames/s per core, so the end-to-end trainer
at batch 4 sees about 20k frames in 20 minutes, while the cached fit takes 8,000 steps of
64 frames in under a minute; fitted on 20k samples (5,000 steps of 4) the head braked
in normal driving (docs/training.md, "The speed-profile head").

Cache: CACHE/<first 16 hex of the checkpoint's SHA-256>/<first 24 hex of the shard's
SHA-256>.npz, one file per scene, written atomically; a run resumes where the last one
stopped, and a cache file that does not load is recomputed with a warning.
"""

from __future__ import annotations

import dataclasses
import io
import math
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from bridgead.data.format import atomic_write_bytes, file_sha256, read_scene

# Per-frame arrays of a cache file: the heads' inputs (bridgead.heads.inputs.HeadInputs) and targets.
INPUT_KEYS = ("path", "speed", "command", "agent_xy", "agent_future", "agent_velocity", "agent_size",
              "confidence", "classes")
TARGET_KEYS = ("ego_future", "ego_future_valid")
# The model's predicted map (HeadInputs.map_points, map_boundary), read by the swerve head.
MAP_KEYS = ("map_points", "map_boundary")
# Inputs derived from the cached ones and the shards' poses when the heads read displacement
# velocities (bridgead.heads.displacement), as the heads stage derives them at run time.
TRACK_KEYS = ("agent_track_velocity", "agent_tracked")
# --target: what is fitted. speed: a fresh speed head alone, on the expert's distance;
# gate: a fresh speed head on it and the gate head beside it, on the distance capped where the
# chosen path is blocked (the plan drives at the lesser; bridgead.training.speed_targets);
# swerve: only a swerve head, beside the input's speed and gate heads, which are kept.
TARGETS = ("speed", "gate", "swerve")
CACHED_KEYS = INPUT_KEYS + TARGET_KEYS + MAP_KEYS


@dataclass(frozen=True)
class SpeedHeadOptions:
    data: tuple[Path, ...]
    checkpoint: Path
    out: Path
    cache: Path
    steps: int = 8000
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 0.3          # towards z = 0, the mode's own timing (docs/training.md)
    seed: int = 0
    workers: int = 2
    threads: int | None = None
    target: str = "gate"
    track_velocity: bool = False       # the heads also read displacement velocities (heads/displacement.py)
    keep_margin: float = 0.0           # swerve: the default keep margin stored with the heads

    def validate(self) -> SpeedHeadOptions:
        problems = []
        if not self.data:
            problems.append("no data directory given")
        if self.steps < 1 or self.batch_size < 1:
            problems.append(f"steps ({self.steps}) and batch size ({self.batch_size}) must be >= 1")
        if not (self.lr > 0 and math.isfinite(self.lr)) or not self.weight_decay >= 0:
            problems.append(f"lr {self.lr} must be > 0 and weight decay {self.weight_decay} >= 0")
        if self.workers < 1:
            problems.append(f"workers must be >= 1, got {self.workers}")
        if self.target not in TARGETS:
            problems.append(f"target must be one of {', '.join(TARGETS)}, got {self.target!r}")
        if not math.isfinite(self.keep_margin):
            problems.append(f"keep margin {self.keep_margin} must be a finite number")
        elif self.keep_margin and self.target != "swerve":
            problems.append(f"a keep margin ({self.keep_margin}) is for --target swerve, not {self.target!r}")
        if self.out.resolve() == self.checkpoint.resolve():
            problems.append(f"--out {self.out} is the input checkpoint (write the result elsewhere)")
        if problems:
            raise ValueError("; ".join(problems))
        return self


# --- collection (one process per worker; the model is loaded once per process) -------------
_worker_model = None


def _init_worker(checkpoint: str, threads: int) -> None:
    global _worker_model
    from bridgead.model.checkpoint import load_checkpoint

    torch.set_num_threads(threads)
    _worker_model, _ = load_checkpoint(checkpoint, None, "cpu")


def scene_arrays(model, frames: list) -> dict[str, np.ndarray]:
    """Play one scene's frames through the frozen model; the head's inputs and targets per
    frame, stacked (F, ...)."""
    from bridgead.data.batching import frames_to_batch
    from bridgead.heads.inputs import from_model_output

    cfg = model.config
    rows: dict[str, list[np.ndarray]] = {k: [] for k in CACHED_KEYS}
    model.reset_memory()
    with torch.no_grad():
        for frame in frames:
            size = (cfg.image_width, cfg.image_height)
            inputs, _ = frames_to_batch([frame], size, cfg.ego_status_dim, "cpu")
            out = model(**inputs)
            found = from_model_output(out, inputs["ego_status"][:, 0].float(), out["agent_valid"])
            for key in INPUT_KEYS + MAP_KEYS:
                rows[key].append(getattr(found, key)[0].numpy())
            rows["ego_future"].append(np.asarray(frame.ego_future, np.float32))
            rows["ego_future_valid"].append(np.asarray(frame.ego_future_valid, bool))
    return {k: np.stack(v) for k, v in rows.items()}


def _collect_scene(task: tuple[str, str]) -> str:
    shard, target = task
    arrays = scene_arrays(_worker_model, read_scene(Path(shard), verify=True))
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_bytes(Path(target), lambda fh: fh.write(buffer.getvalue()))
    return target


def load_cached(path: Path) -> dict[str, np.ndarray] | None:
    """A cache file's arrays, or None (with a warning) when it is unreadable or incomplete."""
    try:
        with np.load(path) as data:
            missing = [k for k in CACHED_KEYS if k not in data.files]
            arrays = {} if missing else {k: data[k] for k in CACHED_KEYS}
    except Exception as exc:            # a truncated or foreign file: recompute it
        warnings.warn(f"{path}: unreadable speed-head cache file ({exc}); recomputing it", stacklevel=2)
        return None
    if missing:                         # written before an input was added: recompute it
        warnings.warn(f"{path}: cache file without {', '.join(missing)}; recomputing it", stacklevel=2)
        return None
    if len({len(v) for v in arrays.values()}) != 1:
        warnings.warn(f"{path}: cache arrays of different lengths; recomputing it", stacklevel=2)
        return None
    return arrays


def collect(opts: SpeedHeadOptions, progress: bool = True) -> tuple[dict[str, np.ndarray], float]:
    """Every frame's head inputs and targets, from the cache where present (computed and
    cached otherwise); returns (arrays stacked over all frames, seconds spent computing)."""
    from bridgead.data.stream import SceneDataset

    dataset = SceneDataset(opts.data)              # the intact scenes; errors for an empty directory
    shards = list(zip(dataset.paths, dataset.meta, strict=True))
    cache_dir = opts.cache / file_sha256(opts.checkpoint)[:16]
    cache_dir.mkdir(parents=True, exist_ok=True)
    targets = [cache_dir / f"{meta['sha256'][:24]}.npz" for _, meta in shards]
    loaded: dict[int, dict[str, np.ndarray]] = {}
    for i, target in enumerate(targets):
        if target.exists():
            arrays = load_cached(target)
            if arrays is not None:
                loaded[i] = arrays
    todo = [i for i in range(len(shards)) if i not in loaded]
    t0 = time.perf_counter()
    if todo:
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=len(todo), desc="speed-head inputs", unit="scene", file=sys.stderr,
                       dynamic_ncols=True)
        threads = opts.threads or 1
        tasks = [(str(shards[i][0]), str(targets[i])) for i in todo]
        with ProcessPoolExecutor(max_workers=min(opts.workers, len(tasks)), initializer=_init_worker,
                                 initargs=(str(opts.checkpoint), threads)) as pool:
            for _ in pool.map(_collect_scene, tasks):
                if bar is not None:
                    bar.update(1)
        if bar is not None:
            bar.close()
        for i in todo:
            arrays = load_cached(targets[i])
            if arrays is None:
                raise RuntimeError(f"{targets[i]}: just written, but does not load")
            loaded[i] = arrays
    parts = [loaded[i] for i in range(len(shards))]
    stacked = {k: np.concatenate([p[k] for p in parts]) for k in CACHED_KEYS}
    from bridgead.heads.path_frame import arc_lengths

    expert = arc_lengths(torch.as_tensor(stacked["ego_future"], dtype=torch.float64))
    stacked["target_expert"] = expert.numpy().astype(np.float32)
    capped, track = opts.target == "gate", opts.track_velocity
    if capped or track:                  # these read the shards again (ground truth, poses)
        extras = [_scene_extras(path, parts[i], capped, track) for i, (path, _) in enumerate(shards)]
        for key in extras[0]:
            stacked[key] = np.concatenate([e[key] for e in extras])
    return stacked, time.perf_counter() - t0


def _scene_extras(shard: Path, arrays: dict[str, np.ndarray], capped: bool,
                  track: bool) -> dict[str, np.ndarray]:
    """One scene's capped target distances (F, T) (bridgead.training.speed_targets) and/or
    its agents' displacement velocities (scene_track_velocity)."""
    from bridgead.training.speed_targets import capped_progress, clear_distance

    frames = read_scene(shard, verify=True)
    if len(frames) != len(arrays["path"]):
        raise RuntimeError(f"{shard}: {len(frames)} frames, but its cache file has {len(arrays['path'])}")
    extras = {}
    if capped:
        clear = clear_distance(frames, arrays["path"], arrays["ego_future"])
        extras["target_capped"] = capped_progress(arrays["ego_future"], clear).astype(np.float32)
    if track:
        extras.update(scene_track_velocity(frames, arrays))
    return extras


def scene_track_velocity(frames: list, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The displacement velocities (F, K, 2) and matches (F, K) of one scene's cached top-k
    agents, frame to frame from the scene's start, as the model's DisplacementTracker gives
    them when it plays the scene (poses as the model receives them: float32)."""
    from bridgead.heads.displacement import displacement_velocity
    from bridgead.model.geometry import relative_pose

    pose = torch.as_tensor(np.stack([f.ego2world for f in frames]), dtype=torch.float32).double()
    stamp = torch.as_tensor([f.timestamp for f in frames], dtype=torch.float64)
    xy = torch.as_tensor(arrays["agent_xy"])
    prev_xy = torch.cat([torch.zeros_like(xy[:1]), xy[:-1]])
    prev_pose = torch.cat([pose[:1], pose[:-1]])
    dt = stamp - torch.cat([torch.zeros(1, dtype=torch.float64), stamp[:-1]])
    first = torch.arange(len(frames)) > 0
    velocity, matched = displacement_velocity(xy, torch.as_tensor(arrays["agent_velocity"]), prev_xy,
                                              relative_pose(prev_pose, pose), dt, first)
    return {"agent_track_velocity": velocity.numpy(), "agent_tracked": matched.numpy()}


# --- fitting --------------------------------------------------------------------------------
def fit(head: torch.nn.Module, arrays: dict[str, np.ndarray], target: str, opts: SpeedHeadOptions,
        progress: bool = True) -> list[float]:
    """Fit `head` on random minibatches of the cached frames (AdamW, cosine schedule, no
    warm-up: the head is small and starts from scratch); returns the per-step losses.
    target "speed": a SpeedHead against the expert's distance (head_losses.progress_loss);
    "gate": the GateHead with a binary cross-entropy on head_losses.gate_labels; "swerve":
    the SwerveHead with a cross-entropy on head_losses.swerve_labels."""
    from bridgead.heads.gate import standing_stop_distance
    from bridgead.heads.inputs import HeadInputs
    from bridgead.training.head_losses import gate_labels, progress_loss
    from bridgead.training.schedule import lr_factor

    data = {k: torch.as_tensor(v) for k, v in arrays.items()}
    n = len(data["speed"])
    if target == "swerve":   # the candidates, their boundary features and labels do not change: once
        data.update(_swerve_frames(head, data))
    generator = torch.Generator().manual_seed(opts.seed)
    optimizer = torch.optim.AdamW(head.parameters(), lr=opts.lr, weight_decay=opts.weight_decay)
    losses = []
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=opts.steps, desc=f"head fit ({target})", file=sys.stderr, dynamic_ncols=True)
    head.train()
    for step in range(opts.steps):
        for group in optimizer.param_groups:
            group["lr"] = opts.lr * lr_factor(step, opts.steps, 0)
        idx = torch.randint(0, n, (opts.batch_size,), generator=generator)
        batch = {k: v[idx] for k, v in data.items()}
        inputs = HeadInputs(**{k: batch[k].float() if batch[k].is_floating_point() else batch[k]
                               for k in INPUT_KEYS + TRACK_KEYS if k in batch})
        valid = batch["ego_future_valid"].bool()
        if target == "gate":
            stop = standing_stop_distance(inputs.path, inputs.agent_xy, inputs.agent_size)
            labels, weights = gate_labels(stop, batch["target_capped"], batch["target_expert"], valid)
            per_agent = F.binary_cross_entropy_with_logits(head.logits(inputs), labels, reduction="none")
            loss = _weighted_mean(per_agent, weights)
        elif target == "swerve":
            logits = head.score(batch["swerve_candidates"], batch["swerve_bounds"], inputs)
            loss = _weighted_mean(F.cross_entropy(logits, batch["swerve_label"], reduction="none"),
                                  batch["swerve_weight"])
        else:
            loss = progress_loss(head(inputs), batch["target_expert"], valid)
        if not torch.isfinite(loss):
            raise FloatingPointError(f"non-finite {target}-head loss at step {step}")
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
        if bar is not None:
            bar.update(1)
            if step % 100 == 0:
                bar.set_postfix(loss=f"{np.mean(losses[-100:]):.3f}")
    if bar is not None:
        bar.close()
    head.eval()
    return losses


def _weighted_mean(values: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """sum(values x weights) / sum(weights), over a weight sum of at least 1 (a minibatch
    with no weighted item gives 0, not NaN)."""
    return (values * weights).sum() / weights.sum().clamp(min=1.0)


def _swerve_frames(head: torch.nn.Module, data: dict[str, torch.Tensor], chunk: int = 1024
                   ) -> dict[str, torch.Tensor]:
    """Per cached frame, the swerve head's candidates (F, C, T, 2), their boundary features
    (F, C, 2), and its label and weight (F,) (head_losses.swerve_labels)."""
    from bridgead.heads.swerve import boundary_features
    from bridgead.training.head_losses import swerve_labels

    parts: dict[str, list[torch.Tensor]] = {k: [] for k in ("candidates", "bounds", "label", "weight")}
    with torch.no_grad():
        for i in range(0, len(data["speed"]), chunk):
            cand = head.candidates(data["path"][i:i + chunk].float(), data["speed"][i:i + chunk].float())
            parts["candidates"].append(cand)
            parts["bounds"].append(boundary_features(cand, data["map_points"][i:i + chunk].float(),
                                                     data["map_boundary"][i:i + chunk].float()))
            label, weight = swerve_labels(cand, data["ego_future"][i:i + chunk].float(),
                                          data["ego_future_valid"][i:i + chunk].bool())
            parts["label"].append(label)
            parts["weight"].append(weight)
    return {f"swerve_{k}": torch.cat(v) for k, v in parts.items()}


def train_speed_head(opts: SpeedHeadOptions, progress: bool = True) -> dict:
    """Collect (or reuse) the cached inputs, fit new heads (TARGETS: `speed` a speed head
    alone; `gate` the speed head, then the gate head beside it; `swerve` only a swerve
    head, the input's heads kept), and write the frozen model with them to opts.out (the
    new checkpoint layout: the model, and the heads' config and state); returns a summary."""
    from bridgead.heads.config import HeadsConfig
    from bridgead.heads.loading import checkpoint_heads, save_model_with_heads
    from bridgead.heads.stage import PlanHeads
    from bridgead.model.checkpoint import checkpoint_meta, model_from_checkpoint, read_checkpoint

    opts.validate()
    if opts.threads:
        torch.set_num_threads(opts.threads)
    data = read_checkpoint(opts.checkpoint)          # a clear error before any work
    source = f"checkpoint {opts.checkpoint}"
    frozen = model_from_checkpoint(data, source)
    meta = checkpoint_meta(data)
    have = checkpoint_heads(data, source)
    swerve = opts.target == "swerve"
    if swerve:
        if have is None or not have.speed:
            raise ValueError(f"{opts.checkpoint}: --target swerve fits the swerve head beside the "
                             "checkpoint's speed heads, and it has none (fit them first)")
        # the swerve head reads what the checkpoint's heads read
        opts = dataclasses.replace(opts, track_velocity=have.track_velocity)
    arrays, collect_s = collect(opts, progress)
    torch.manual_seed(opts.seed)
    hidden = frozen.config.embed_dims
    if swerve:        # the input's heads are kept; only the swerve head is new
        config = dataclasses.replace(have, swerve=True, swerve_keep_margin=opts.keep_margin)
        heads = PlanHeads(config, frozen.config)
        kept = {k: v for k, v in data["heads"]["state"].items() if not k.startswith("swerve.")}
        result = heads.load_state_dict(kept, strict=False)
        if result.unexpected_keys or any(not k.startswith("swerve.") for k in result.missing_keys):
            raise ValueError(f"{opts.checkpoint}: its heads' weights do not match their config")
        fits_todo = [("swerve", "swerve")]
    else:             # fresh heads, and no swerve head (it is fitted beside the others)
        config = HeadsConfig(speed=True, gate=opts.target == "gate", track_velocity=opts.track_velocity,
                             hidden=hidden)
        heads = PlanHeads(config, frozen.config)
        fits_todo = [("speed", "speed")] + ([("gate", "gate")] if config.gate else [])
    window = max(1, min(100, opts.steps // 4))          # loss means over the first / last steps
    fits = []
    for name, target in fits_todo:
        head = getattr(heads, name)
        t0 = time.perf_counter()
        losses = fit(head, arrays, target, opts, progress)
        fits.append({"head": name, "target": target, "loss_start": float(np.mean(losses[:window])),
                     "loss_end": float(np.mean(losses[-window:])), "fit_s": time.perf_counter() - t0})
    summary = {"checkpoint": str(opts.checkpoint), "checkpoint_sha256": file_sha256(opts.checkpoint),
               "data": [str(d) for d in opts.data], "frames": int(len(arrays["speed"])), "steps": opts.steps,
               "batch_size": opts.batch_size, "lr": opts.lr, "weight_decay": opts.weight_decay,
               "seed": opts.seed, "target": opts.target, "track_velocity": opts.track_velocity,
               "keep_margin": opts.keep_margin,
               "loss_window": window,
               "loss_start": fits[0]["loss_start"], "loss_end": fits[0]["loss_end"], "fits": fits,
               "collect_s": collect_s, "fit_s": sum(f["fit_s"] for f in fits)}
    save_model_with_heads(opts.out, frozen, heads, {**meta, "speed_head": summary})
    return {"out": str(opts.out), **summary}
