"""Learning-rate schedule: linear warm-up, then cosine annealing (Loshchilov & Hutter, SGDR).

The paper trains with AdamW and cosine annealing; warm-up is the usual companion for
transformer heads trained from scratch (SparseDrive's configs warm up linearly too).
"""

from __future__ import annotations

import math


def lr_factor(step: int, total_steps: int, warmup_steps: int, min_ratio: float = 0.05) -> float:
    """Multiplier of the base learning rate at optimiser step `step` (0-based).

    Linear from 1/warmup to 1 over the first `warmup_steps`, then cosine from 1 down to
    `min_ratio` at `total_steps`.
    """
    if total_steps <= 0:
        raise ValueError(f"total_steps must be > 0, got {total_steps}")
    warmup_steps = max(0, min(warmup_steps, total_steps - 1))
    if step < warmup_steps:
        return (step + 1) / warmup_steps
    span = max(1, total_steps - warmup_steps)
    progress = min(1.0, (step - warmup_steps) / span)
    return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))
