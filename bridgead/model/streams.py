"""Per-stream state of the modules that remember the last frame (one stream per batch element)."""

from __future__ import annotations

import torch


class StreamState:
    """A `state` dict of per-stream tensors, with a `valid` (B,) flag per stream."""

    state: dict[str, torch.Tensor] | None = None

    def reset(self, mask: torch.Tensor | None = None) -> None:
        """Forget all streams, or those where mask (B,) is True."""
        if self.state is None or mask is None:
            self.state = None
            return
        self.state["valid"] = self.state["valid"] & ~mask.to(self.state["valid"].device)
