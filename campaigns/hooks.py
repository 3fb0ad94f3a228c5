"""Per-run logging hooks (docs/internal_apis.md). The runner calls them; the base class
does nothing. `RunOptions.hooks_factory(job)` builds one per run (e.g. a rerun recorder)."""

from __future__ import annotations

from typing import Any


class RunHooks:
    def on_start(self, world: Any, scenario: Any, job: Any) -> None:
        """After the world is built and reset, before the first step."""

    def on_plan(self, t: float, observation: Any, plan: Any) -> None:
        """After each (safety-filtered) plan, at 2 Hz."""

    def on_control(self, t: float, state: Any, actuation: Any, reference: Any, tracker_info: Any) -> None:
        """After each tracker step, at the tracker's rate."""

    def on_end(self, row: dict[str, Any]) -> None:
        """With the finished run's row (status ok or error)."""
