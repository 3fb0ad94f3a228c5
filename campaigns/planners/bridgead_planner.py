"""The `bridgead` planner: bridgead.adapter.BridgeADPlanner (owner: model), built lazily."""

from __future__ import annotations

import os
from typing import Any

from bridgead.interface import Planner


def build_bridgead_planner(spec: dict[str, Any]) -> Planner:
    from bridgead.adapter import BridgeADPlanner

    threads = int(os.environ.get("BRIDGEAD_TORCH_THREADS", "1"))
    kwargs: dict[str, Any] = {"checkpoint": spec.get("checkpoint"), "num_threads": threads}
    if spec.get("config"):
        kwargs["config"] = spec["config"]
    if spec.get("device"):
        kwargs["device"] = spec["device"]
    if spec.get("swerve_keep_margin") is not None:
        kwargs["swerve_keep_margin"] = spec["swerve_keep_margin"]
    if spec.get("heads") is not None:
        kwargs["heads"] = spec["heads"]
    return BridgeADPlanner(**kwargs)


def unavailable_reason(spec: dict[str, Any]) -> str | None:
    """Why a `bridgead` planner cannot be built here (checked before a campaign starts), or None:
    a missing checkpoint, a heads choice naming a head it lacks, a keep margin without a
    swerve head among the heads that run."""
    from pathlib import Path

    from bridgead.adapter import DEFAULT_CHECKPOINT

    ckpt = spec.get("checkpoint")
    if ckpt is not None:
        if not Path(ckpt).is_file():
            return f"checkpoint {ckpt} does not exist"
    elif (spec.get("config") in (None, "cpu")) and DEFAULT_CHECKPOINT.is_file():
        ckpt = DEFAULT_CHECKPOINT
    else:
        return (f"no checkpoint given and no shipped default at {DEFAULT_CHECKPOINT}; set planner.checkpoint "
                "in the campaign file, or use --planner expert")
    heads, margin = spec.get("heads"), spec.get("swerve_keep_margin")
    if heads is None and margin is None:
        return None
    from bridgead.heads.config import select
    from bridgead.heads.loading import checkpoint_heads
    from bridgead.model.checkpoint import read_checkpoint
    try:
        source = f"checkpoint {ckpt}"
        have = checkpoint_heads(read_checkpoint(ckpt), source)
        running = select(have, "all" if heads is None else heads, source)
    except ValueError as exc:
        return f"heads: {exc}"
    if margin is not None and (have is None or not have.swerve):
        return f"swerve_keep_margin is set, but checkpoint {ckpt} has no swerve head"
    if margin is not None and (running is None or not running.swerve):
        return f"swerve_keep_margin is set, but the heads that run ({heads}) have no swerve head"
    return None
