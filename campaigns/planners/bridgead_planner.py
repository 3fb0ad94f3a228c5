"""The `bridgead` planner: bridgead.adapter.BridgeADPlanner (owner: model), built lazily."""

from __future__ import annotations

import os
from typing import Any

from bridgead.interface import Planner


def build_bridgead_planner(spec: dict[str, Any]) -> Planner:
    try:
        from bridgead.adapter import BridgeADPlanner
    except ImportError as exc:
        raise RuntimeError(f"planner 'bridgead' needs bridgead.adapter.BridgeADPlanner, which is missing "
                           f"({exc})") from None
    threads = int(os.environ.get("BRIDGEAD_TORCH_THREADS", "1"))
    kwargs: dict[str, Any] = {"checkpoint": spec.get("checkpoint"), "num_threads": threads}
    if spec.get("config"):
        kwargs["config"] = spec["config"]
    if spec.get("device"):
        kwargs["device"] = spec["device"]
    return BridgeADPlanner(**kwargs)
