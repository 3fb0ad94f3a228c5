"""The swerve head: which sideways shift of the chosen path the ego drives.

Why: the planning modes of this small model are speed variants of one lane-keeping path
(docs/training.md, "Clearance-capped targets and the limit head"), so the speed and gate
heads can only brake, and an oncoming vehicle in the ego's lane is met in every run
however hard they brake. This head offers the path shifted sideways by each of
SWERVE_OFFSETS_M, the shift growing along the path as a quintic over an evasive length
(the expert's: max(14 m, 2.1 s x speed), campaigns/planners/expert.py), scores each
candidate from the detected agents in that candidate's frame (path_frame.AgentEncoder, a
shared MLP per agent, the maximum over agents) and from the model's own road-boundary
polylines (does the candidate cross one, how close it comes), and the plan follows the
best one; the speed and gate heads then time that path. Fitted on cached frozen outputs
with a cross-entropy against the candidate nearest the expert's future
(bridgead.training.speed_head, `--target swerve`).

Shapes: B streams, C candidates, N agents, T plan steps, Nm map polylines of P points.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bridgead.heads.inputs import AGENT_FIELDS, HeadInputs
from bridgead.heads.path_frame import STILL_M, AgentEncoder, arc_lengths
from bridgead.model.layers import mlp

SWERVE_OFFSETS_M = (-3.5, -1.75, 0.0, 1.75, 3.5)   # left positive; a lane is 3.5 m wide
KEEP_INDEX = SWERVE_OFFSETS_M.index(0.0)            # the mode's own path
EVASIVE_S = 2.1            # s, the expert's evasive lane change (campaigns/planners/expert.py)
MIN_CHANGE_M = 14.0        # m, its shortest lateral manoeuvre
BOUNDARY_MIN_SCORE = 0.3   # a predicted polyline is a road boundary when its sigmoid score reaches this
BOUNDARY_CLIP_M = 5.0      # the boundary distance feature saturates here


def path_tangents(path: torch.Tensor) -> torch.Tensor:
    """(B, T, 2) waypoints from the origin -> (B, T, 2) unit directions of travel at them
    (central differences; +x where the path stands still)."""
    line = torch.cat([torch.zeros_like(path[:, :1]), path], dim=1)                     # (B, T + 1, 2)
    ahead = torch.cat([line[:, 2:], line[:, -1:] + (line[:, -1:] - line[:, -2:-1])], dim=1)
    delta = ahead - line[:, :-1]                                                        # (B, T, 2)
    norm = delta.norm(dim=-1, keepdim=True)
    forward = torch.zeros_like(delta)
    forward[..., 0] = 1.0
    return torch.where(norm > 1e-3, delta / norm.clamp(min=1e-3), forward)


def offset_paths(path: torch.Tensor, speed: torch.Tensor,
                 offsets: tuple[float, ...] = SWERVE_OFFSETS_M) -> torch.Tensor:
    """path (B, T, 2) the chosen mode, speed (B,) m/s -> (B, C, T, 2): the path shifted to
    its left by each offset (m), the shift rising from 0 at the ego as a quintic (zero
    slope and curvature at both ends) to the full offset at the evasive length along it.
    A path shorter than STILL_M (the ego standing) is not shifted."""
    s = arc_lengths(path)                                                               # (B, T)
    length = torch.clamp(speed.to(path) * EVASIVE_S, min=MIN_CHANGE_M)[:, None]
    u = (s / length).clamp(0.0, 1.0)
    rise = 10 * u**3 - 15 * u**4 + 6 * u**5                                             # (B, T)
    rise = torch.where(s[:, -1:] > STILL_M, rise, torch.zeros_like(rise))
    t = path_tangents(path)
    normal = torch.stack([-t[..., 1], t[..., 0]], dim=-1)                              # (B, T, 2) left
    shift = torch.as_tensor(offsets, dtype=path.dtype, device=path.device)              # (C,)
    return path[:, None] + shift[None, :, None, None] * (rise[:, None, :, None] * normal[:, None])


def segments_cross(p0: torch.Tensor, p1: torch.Tensor, q0: torch.Tensor, q1: torch.Tensor) -> torch.Tensor:
    """Broadcast segment pairs (..., 2) -> (...) bool: the segments p0-p1 and q0-q1 cross."""
    def side(a, b, c):
        ab, ac = b - a, c - a
        return ab[..., 0] * ac[..., 1] - ab[..., 1] * ac[..., 0]
    return (side(p0, p1, q0) * side(p0, p1, q1) < 0) & (side(q0, q1, p0) * side(q0, q1, p1) < 0)


def boundary_features(candidates: torch.Tensor, map_points: torch.Tensor,
                      map_boundary: torch.Tensor) -> torch.Tensor:
    """candidates (B, C, T, 2), map_points (B, Nm, P, 2) predicted polylines, map_boundary
    (B, Nm) their road-boundary probability -> (B, C, 2): whether the candidate (from
    the ego through its waypoints) crosses a road boundary (0/1), and the least distance
    of its waypoints to a boundary's points (m, over BOUNDARY_CLIP_M; the clip without one)."""
    b, c, t, _ = candidates.shape
    keep = map_boundary >= BOUNDARY_MIN_SCORE                                           # (B, Nm)
    line = torch.cat([torch.zeros_like(candidates[:, :, :1]), candidates], dim=2)      # (B, C, T + 1, 2)
    p0, p1 = line[:, :, None, :-1, None], line[:, :, None, 1:, None]                   # (B, C, 1, T, 1, 2)
    q0, q1 = map_points[:, None, :, None, :-1], map_points[:, None, :, None, 1:]       # (B, 1, Nm, 1, P-1, 2)
    cross = segments_cross(p0, p1, q0, q1) & keep[:, None, :, None, None]              # (B, C, Nm, T, P-1)
    crossed = cross.flatten(2).any(dim=-1).to(candidates.dtype)                        # (B, C)
    dist = (candidates[:, :, None, :, None] - map_points[:, None, :, None]).norm(dim=-1)   # (B, C, Nm, T, P)
    dist = dist.masked_fill(~keep[:, None, :, None, None], BOUNDARY_CLIP_M)
    near = dist.flatten(2).amin(dim=-1).clamp(max=BOUNDARY_CLIP_M) if dist.shape[2] else \
        torch.full((b, c), BOUNDARY_CLIP_M).to(candidates)
    return torch.stack([crossed, near / BOUNDARY_CLIP_M], dim=-1)


def choose(logits: torch.Tensor, keep_margin: float = 0.0) -> torch.Tensor:
    """(B, C) logits -> (B,) the chosen candidate: the highest, where a shifted one must beat
    the mode's own (KEEP_INDEX) by more than keep_margin; ties keep."""
    bonus = (keep_margin + 1e-6) * F.one_hot(torch.tensor(KEEP_INDEX), logits.shape[1]).to(logits)
    return (logits + bonus).argmax(dim=1)


class SwerveHead(nn.Module):
    """Scores the sideways shifts of the chosen path (offset_paths): per candidate, the
    agents' features in its frame through a shared MLP and the maximum over agents, the
    ego features, the candidate's offset (one-hot) and its road-boundary features -> one
    logit. An untrained head (zero last layer: every logit ties, and ties keep the mode's
    path) keeps it. It reads every agent given (not agent_valid)."""

    def __init__(self, encoder: AgentEncoder, hidden: int, offsets: tuple[float, ...] = SWERVE_OFFSETS_M
                 ) -> None:
        super().__init__()
        self.encoder = encoder
        self.offsets = tuple(offsets)
        self.agent = mlp(encoder.agent_dims + encoder.ego_dims, hidden, hidden)
        self.out = mlp(hidden + encoder.ego_dims + len(self.offsets) + 2, hidden, 1)
        nn.init.zeros_(self.out[-1].weight)
        nn.init.zeros_(self.out[-1].bias)

    def candidates(self, path: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        """(B, T, 2), (B,) -> (B, C, T, 2) the shifted paths."""
        return offset_paths(path.detach(), speed.detach(), self.offsets)

    def scored(self, inputs: HeadInputs) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (candidates (B, C, T, 2), logits (B, C)); needs inputs.map_points and map_boundary."""
        if inputs.map_points is None or inputs.map_boundary is None:
            raise ValueError("the swerve head reads the predicted map: give map_points and map_boundary")
        cand = self.candidates(inputs.path, inputs.speed)
        bounds = boundary_features(cand, inputs.map_points.detach(), inputs.map_boundary.detach())
        return cand, self.score(cand, bounds, inputs)

    def score(self, candidates: torch.Tensor, bounds: torch.Tensor, inputs: HeadInputs) -> torch.Tensor:
        """logits (B, C) from the candidates (B, C, T, 2), their boundary_features (B, C, 2)
        and the agents, speed and command of inputs (its path is not read; the fit computes
        candidates and bounds once per frame, as they do not change)."""
        b, c = candidates.shape[:2]
        # every candidate as its own row: (B * C, ...)
        agents = {k: getattr(inputs, k) for k in AGENT_FIELDS + ("agent_track_velocity", "agent_tracked")}
        rows = HeadInputs(path=candidates.flatten(0, 1), speed=inputs.speed.repeat_interleave(c, dim=0),
                          command=inputs.command.repeat_interleave(c, dim=0),
                          **{k: v.repeat_interleave(c, dim=0) if v is not None else None
                             for k, v in agents.items()})
        features, ego = self.encoder(rows)
        h = self.agent(features)                                                         # (B C, N, H)
        pooled = h.amax(dim=1) if h.shape[1] else torch.zeros(b * c, h.shape[-1]).to(h)
        which = torch.eye(c).to(h)[None].expand(b, -1, -1).flatten(0, 1)             # (B C, C)
        return self.out(torch.cat([pooled, ego, which, bounds.flatten(0, 1)], dim=-1)).reshape(b, c)

    def forward(self, inputs: HeadInputs, keep_margin: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (the chosen candidate's path (B, T, 2), its offset (B,) m left). Ties (an
        untrained head) keep the mode's path, and so does a shift whose logit is not
        keep_margin above the mode's own."""
        cand, z = self.scored(inputs)
        best = choose(z, keep_margin)                                                    # (B,)
        chosen = cand[torch.arange(len(best)), best]
        shift = torch.as_tensor(self.offsets, dtype=inputs.path.dtype, device=inputs.path.device)[best]
        return chosen, shift
