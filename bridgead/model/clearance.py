"""Clearance-aware planning scores: a learned score term from how close each planning
mode passes to the detected agents' predicted motion.

Why: the planning queries never see where their own waypoints end up (the waypoints
are decoded from them afterwards), so the mode score cannot tell a mode that runs into
a detected car from one that stops short of it. This module gives the score head that
geometry explicitly: for every mode and plan step, a confidence-weighted occupancy of
the detected agents (their most likely predicted mode) around the ego's footprint
centre at several length scales (the nearest agent counts); a small MLP maps it to a
score offset. Everything it
reads is the model's own output, detached (no ground truth, no hand-set rule): what
the occupancy means for the score is learned by imitation like the rest of the score.
This testbed's addition, not the paper's; `BridgeADConfig.plan_clearance_score`.

Shapes: B streams, Mp planning modes, N agents, M motion modes, T plan steps, S scales.
"""

from __future__ import annotations

import torch
from torch import nn

from bridgead.model.layers import mlp

SCALES_M = (1.5, 3.0, 6.0)        # occupancy kernel widths (m): touching, close, near
EGO_CENTRE_AHEAD_M = 1.4          # footprint centre ahead of the rear axle (4.5 m car, 0.85 m overhang)
STILL_M = 0.05                    # a step shorter than this keeps the previous heading


def footprint_centres(waypoints: torch.Tensor) -> torch.Tensor:
    """(..., T, 2) rear-axle waypoints -> (..., T, 2) footprint centres, placed ahead along
    the heading of the path into each waypoint (the +x axis until the path moves)."""
    prev = torch.cat([torch.zeros_like(waypoints[..., :1, :]), waypoints[..., :-1, :]], dim=-2)
    step = waypoints - prev
    length = step.norm(dim=-1, keepdim=True)
    heading = torch.zeros_like(step)
    heading[..., 0] = 1.0
    moving = (length > STILL_M).expand_as(step)
    heading = torch.where(moving, step / length.clamp(min=STILL_M), heading)
    # Standing still after moving keeps the last moving heading.
    for t in range(1, heading.shape[-2]):
        still = ~moving[..., t, :]
        heading[..., t, :] = torch.where(still, heading[..., t - 1, :], heading[..., t, :])
    return waypoints + EGO_CENTRE_AHEAD_M * heading


def agent_occupancy(ego_xy: torch.Tensor, agent_xy: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """ego_xy (B, Mp, T, 2), agent_xy (B, N, T, 2), weight (B, N) -> (B, Mp, T, S): the
    largest over agents of weight * exp(-d^2 / (2 s^2)) for each scale s of SCALES_M.

    The largest, not the sum: a sum over the hundreds of low-confidence detections gave
    every mode about the same background (a braking mode that lingers behind a car
    collected more than a mode driving through it), so it did not tell them apart."""
    d2 = ((ego_xy[:, :, None] - agent_xy[:, None]) ** 2).sum(dim=-1)                    # (B, Mp, N, T)
    scales = torch.tensor(SCALES_M, dtype=ego_xy.dtype, device=ego_xy.device)
    kernel = torch.exp(-d2[..., None] / (2 * scales ** 2))                               # (B, Mp, N, T, S)
    return (weight[:, None, :, None, None] * kernel).amax(dim=2)


def mode_occupancy(plan_modes: torch.Tensor, agent_xy: torch.Tensor, motion: torch.Tensor,
                   motion_scores: torch.Tensor, confidence: torch.Tensor,
                   agent_valid: torch.Tensor | None) -> torch.Tensor:
    """The occupancy features (B, Mp, T, S) of every planning mode, from detached inputs:
    plan_modes (B, Mp, T, 2) ego frame; agent_xy (B, N, 2) centres; motion (B, N, M, T_mot,
    2) offsets from the centres (the most likely mode by motion_scores (B, N, M) is used);
    confidence (B, N) in [0, 1]; agent_valid (B, N) bool or None (all)."""
    t = plan_modes.shape[-2]
    best = motion_scores.detach().argmax(dim=-1)                                         # (B, N)
    idx = best[:, :, None, None, None].expand(-1, -1, 1, t, 2)
    path = motion.detach()[..., :t, :].gather(2, idx).squeeze(2)                         # (B, N, T, 2)
    future = agent_xy.detach()[:, :, None] + path
    weight = confidence.detach()
    if agent_valid is not None:
        weight = weight * agent_valid.to(weight.dtype)
    return agent_occupancy(footprint_centres(plan_modes.detach()), future, weight)


class ClearanceBrake(nn.Module):
    """Learned braking along each planning mode: per-step factors f_t in (0, 1] scale the
    mode's step displacements (direction kept, progress shortened; f = 0 from some step
    on is a stop), predicted from the mode's occupancy features and the ego speed. The
    factors start at about 1 (f = exp(-softplus(z)), z's bias at -6 with zero weights),
    so adding the module to a trained model changes its plans by under 0.3 %."""

    Z_START = -6.0

    def __init__(self, t_plan: int, hidden: int) -> None:
        super().__init__()
        self.net = mlp(t_plan * len(SCALES_M) + 1, hidden, t_plan)
        nn.init.zeros_(self.net[-1].weight)
        nn.init.constant_(self.net[-1].bias, self.Z_START)

    def forward(self, plan_modes: torch.Tensor, occupancy: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        """plan_modes (B, Mp, T, 2), occupancy (B, Mp, T, S), speed (B,) m/s -> braked
        modes (B, Mp, T, 2)."""
        b, mp = plan_modes.shape[:2]
        speed_feature = (speed.detach() / 10.0)[:, None, None].expand(b, mp, 1)
        z = self.net(torch.cat([occupancy.flatten(start_dim=-2), speed_feature], dim=-1))   # (B, Mp, T)
        factor = torch.exp(-nn.functional.softplus(z))
        steps = torch.diff(plan_modes, dim=-2, prepend=torch.zeros_like(plan_modes[..., :1, :]))
        return torch.cumsum(factor[..., None] * steps, dim=-2)


class ClearanceScore(nn.Module):
    """Planning-mode score offsets (B, Mp) from the occupancy features; starts at zero
    (the last layer is zero-initialised), so adding it to a trained model changes nothing
    until it is trained."""

    def __init__(self, t_plan: int, hidden: int) -> None:
        super().__init__()
        self.net = mlp(t_plan * len(SCALES_M), hidden, 1)
        nn.init.zeros_(self.net[-1].weight)
        nn.init.zeros_(self.net[-1].bias)

    def forward(self, occupancy: torch.Tensor) -> torch.Tensor:
        """occupancy (B, Mp, T, S) from mode_occupancy -> score offsets (B, Mp)."""
        return self.net(occupancy.flatten(start_dim=-2)).squeeze(-1)
