"""Planners by name (docs/internal_apis.md): `build_planner(spec) -> Planner`.

Every planner implements bridgead.interface.Planner and may set `needs_images`
(default True): the runner renders the six cameras only for planners that look at them.
"""

from __future__ import annotations

from typing import Any

from bridgead.interface import Planner

PLANNER_NAMES = ("bridgead", "expert", "no_action", "constant_velocity", "stop", "http")


def needs_images(planner: Planner) -> bool:
    return bool(getattr(planner, "needs_images", True))


def build_planner(spec: dict[str, Any] | str) -> Planner:
    """A planner from a campaign's `planner:` mapping (or just its name)."""
    if isinstance(spec, str):
        spec = {"name": spec}
    spec = {k: v for k, v in dict(spec).items() if v is not None}
    name = spec.pop("name", None)
    if name == "expert":
        from campaigns.planners.expert import ExpertPlanner
        return ExpertPlanner()
    if name == "no_action":
        from campaigns.planners.simple import NoActionPlanner
        return NoActionPlanner()
    if name == "constant_velocity":
        from campaigns.planners.simple import ConstantVelocityPlanner
        return ConstantVelocityPlanner()
    if name == "stop":
        from campaigns.planners.simple import StopPlanner
        return StopPlanner()
    if name == "bridgead":
        from campaigns.planners.bridgead_planner import build_bridgead_planner
        return build_bridgead_planner(spec)
    if name == "http":
        from campaigns.planners.http import build
        return build(spec)
    raise ValueError(f"unknown planner {name!r}; known: {', '.join(PLANNER_NAMES)}")
