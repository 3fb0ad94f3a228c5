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
    return BridgeADPlanner(**kwargs)


def unavailable_reason(spec: dict[str, Any]) -> str | None:
    """Why a `bridgead` planner cannot be built here (checked before a campaign starts), or None."""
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
    if spec.get("swerve_keep_margin") is not None:
        from bridgead.model.checkpoint import read_checkpoint
        try:
            has_swerve = bool(read_checkpoint(ckpt)["config"].get("plan_swerve_head"))
        except ValueError as exc:
            return str(exc)
        if not has_swerve:
            return f"swerve_keep_margin is set, but checkpoint {ckpt} has no swerve head"
    return None
