"""Losses and labels of the plan-refinement heads (bridgead.heads), fitted by speed_head.py.

Shapes: B frames, N agents, C swerve candidates, T plan steps.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from bridgead.heads.path_frame import path_coordinates
from bridgead.heads.swerve import KEEP_INDEX

# a shifted candidate is the swerve label only when this much nearer than the mode's own
LABEL_MARGIN_M = 0.25


def progress_loss(progress: torch.Tensor, target: torch.Tensor, valid: torch.Tensor,
                  weight: torch.Tensor | None = None) -> torch.Tensor:
    """The speed head's loss: smooth L1 (m) between its progress (B, T) and the target
    distances (B, T) (the expert's: arc_lengths of its future), over the steps whose every
    step up to them is valid (B, T) (the distance is cumulative); weight (B,) per-frame
    factors or None."""
    valid = valid.long().cumprod(dim=-1).bool()
    w = valid.to(progress.dtype)
    if weight is not None:
        w = w * weight.to(progress.dtype).reshape(-1, 1)
    per_step = F.smooth_l1_loss(progress, target.to(progress.dtype), reduction="none")
    return (per_step * w).sum() / w.sum().clamp(min=1.0)


def gate_labels(stop: torch.Tensor, capped: torch.Tensor, expert: torch.Tensor, valid: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """The gate head's targets: stop (B, N) standing_stop_distance of each agent, capped and
    expert (B, T) the target distances (speed_targets), valid (B, T) -> (labels, weights),
    each (B, N). At the last step, where the cap binds (more than 0.5 m short of the
    expert's distance), an agent whose stop distance is within 3 m of the capped distance
    blocks (label 1); an agent that would stop the ego more than 2.5 m short of the capped
    distance (the expert's where nothing binds) and explains nothing does not (label 0);
    the others (beyond where the ego gets to) carry no weight: stopping for them changes
    nothing."""
    ok = valid.all(dim=-1)[:, None]
    cap, exp = capped[:, -1:], expert[:, -1:]
    explains = ok & (cap < exp - 0.5) & ((stop - cap).abs() < 3.0)
    false_blocker = ok & (stop < cap - 2.5) & ~explains
    return explains.to(stop.dtype), (explains | false_blocker).to(stop.dtype)


def swerve_labels(candidates: torch.Tensor, expert: torch.Tensor, valid: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """candidates (B, C, T, 2) with the mode's own path at KEEP_INDEX, expert (B, T, 2) the
    expert's future, valid (B, T) -> (label (B,) the candidate whose path lies nearest the
    expert's waypoints (mean |lateral distance| over the steps), the mode's own unless
    another is LABEL_MARGIN_M nearer (a braking or standing expert says little about the
    side); weight (B,) 1 where every step is valid)."""
    b, c = candidates.shape[:2]
    pts = expert[:, None, None].expand(-1, c, -1, -1, -1).flatten(0, 1)                # (B C, 1, T, 2)
    _, d = path_coordinates(pts, candidates.flatten(0, 1))                               # (B C, 1, T)
    err = d.abs()[:, 0].reshape(b, c, -1).mean(dim=-1)                                   # (B, C)
    best = err.argmin(dim=1)
    nearer = err.gather(1, best[:, None])[:, 0] < err[:, KEEP_INDEX] - LABEL_MARGIN_M
    label = torch.where(nearer, best, torch.full_like(best, KEEP_INDEX))
    return label, valid.all(dim=-1).to(candidates.dtype)
