"""Safety post-processing between planner and tracker (the paper's "Post-proc." rows).

Selected in the campaign file with `safety: {name: ...}`:

- `none`: pass-through (default).
- `rescore`: collision-aware re-scoring of the planner's own planning modes,
  SparseDrive-style: a mode whose footprint meets a detected agent's predicted motion
  is dropped unless all do.
- `tracker`: the tracker-level variant: the detected agents and their predicted motion
  go to the tracker as obstacles (the MPC keeps the ego footprint clear of them with
  linearised constraints), and the plan becomes a stop along its path when no
  planning mode is free.
- `rescore_tracker`: both.

Every layer uses only the plan's aux outputs (detections, predicted motion, planning
modes and scores), never ground truth. A plan without the aux a layer needs passes
unchanged, and the layer counts it (`stats`).

API (docs/internal_apis.md): `build_safety(spec) -> SafetyLayer` with
`filter_plan(plan, observation) -> Plan` and `obstacles(plan, observation) ->
list[PredictedObstacle] | None`; `reset()` before every run; `stats` per run.
"""

from __future__ import annotations

from typing import Any

from campaigns.safety.layers import (
    SAFETY_NAMES,
    NoSafety,
    SafetyLayer,
    SafetySpec,
    build_safety,
)

__all__ = ["SAFETY_NAMES", "NoSafety", "SafetyLayer", "SafetySpec", "build_safety", "describe"]


def describe(spec: dict[str, Any] | None) -> str:
    """One line naming the layer a result used, for summaries and reports."""
    name = (spec or {}).get("name", "none")
    return {"none": "none", "rescore": "rescore (collision-aware mode re-scoring)",
            "tracker": "tracker (predicted agents as MPC constraints, stop when no mode is free)",
            "rescore_tracker": "rescore + tracker"}.get(name, str(name))
