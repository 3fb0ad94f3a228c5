"""Checkpoint files: the model checkpoint the adapter loads, and the trainer's resume state.

Model checkpoint (`--out CKPT`, what `bridgead.adapter` and `eval-openloop` read), a
plain dict loadable with torch.load(weights_only=True):
    bridgead.model.checkpoint's layout (version 2): "config": BridgeADConfig.to_dict(),
    "model": state_dict, "heads": None (the trainer fits the paper's model; the heads are
    added by train-speed-head), "meta": {"stage", "steps", "ablations", "data", "wall_s", ...}

Trainer state (`CKPT.state.pt` next to it): model + optimiser + scheduler + sampler +
RNG states + counters, everything a resumed run needs to continue exactly. Both are
written to a temporary name and renamed, so an interruption never leaves a torn file.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

# One format, owned by the model package; read it back with bridgead.model.checkpoint.read_checkpoint.
from bridgead.model.checkpoint import checkpoint_record


def atomic_torch_save(obj: object, path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def save_model_checkpoint(path: Path, model: torch.nn.Module, config_dict: dict, meta: dict) -> None:
    """Write the adapter-facing checkpoint (float32 weights on the CPU)."""
    atomic_torch_save(checkpoint_record(config_dict, model.state_dict(), meta), path)


def state_path(ckpt_path: Path) -> Path:
    """Where the trainer keeps its resume state for a run writing ckpt_path."""
    ckpt_path = Path(ckpt_path)
    return ckpt_path.with_name(ckpt_path.name + ".state.pt")


def stage1_path(ckpt_path: Path) -> Path:
    """The stage-1 (perception) checkpoint a two-stage run leaves next to its output."""
    ckpt_path = Path(ckpt_path)
    stem = ckpt_path.name[:-3] if ckpt_path.name.endswith(".pt") else ckpt_path.name
    return ckpt_path.with_name(stem + ".stage1.pt")
