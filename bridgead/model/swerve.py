"""The swerve head: which sideways shift of the chosen path the ego drives.

Why: the planning modes of this small model are speed variants of one lane-keeping path
(docs/training.md, "Clearance-capped targets and the limit head"), so the speed and gate
heads can only brake, and an oncoming vehicle in the ego's lane is met in every run
however hard they brake. This head offers the path shifted sideways by each of
SWERVE_OFFSETS_M, the shift growing along the path as a quintic over an evasive length
(the expert's: max(14 m, 2.1 s x speed), campaigns/planners/expert.py), scores each
candidate from the detected agents in that candidate's frame (the features the other
heads read, a shared MLP per agent, the maximum over agents) and from the model's own
road-boundary polylines (does the candidate cross one, how close it comes), and the plan
follows the best one; the speed and gate heads then time that path. Trained as a third
stage on cached frozen outputs with a cross-entropy against the candidate nearest the
expert's future (bridgead.training.speed_head, `--target swerve`). Everything it reads
is the model's own output (no ground truth at run time). This testbed's addition, not
the paper's; `BridgeADConfig.plan_swerve_head`.

Shapes: B streams, C candidates, N agents, T plan steps, Nm map polylines of P points.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bridgead.model.layers import mlp
from bridgead.model.speed_profile import STILL_M, _PathAgentHead, arc_lengths, path_coordinates

SWERVE_OFFSETS_M = (-3.5, -1.75, 0.0, 1.75, 3.5)   # left positive; a lane is 3.5 m wide
KEEP_INDEX = SWERVE_OFFSETS_M.index(0.0)            # the mode's own path
EVASIVE_S = 2.1            # s, the expert's evasive lane change (campaigns/planners/expert.py)
MIN_CHANGE_M = 14.0        # m, its shortest lateral manoeuvre
BOUNDARY_MIN_SCORE = 0.3   # a predicted polyline is a road boundary when its sigmoid score reaches this
BOUNDARY_CLIP_M = 5.0      # the boundary distance feature saturates here
BOUNDARY_CLASS = 1         # bridgead.interface.MAP_CLASSES: lane_divider, road_boundary, ped_crossing


def _tangents(path: torch.Tensor) -> torch.Tensor:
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
    t = _tangents(path)
    normal = torch.stack([-t[..., 1], t[..., 0]], dim=-1)                              # (B, T, 2) left
    shift = torch.as_tensor(offsets, dtype=path.dtype, device=path.device)              # (C,)
    return path[:, None] + shift[None, :, None, None] * (rise[:, None, :, None] * normal[:, None])


def _segments_cross(p0: torch.Tensor, p1: torch.Tensor, q0: torch.Tensor, q1: torch.Tensor) -> torch.Tensor:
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
    cross = _segments_cross(p0, p1, q0, q1) & keep[:, None, :, None, None]             # (B, C, Nm, T, P-1)
    crossed = cross.flatten(2).any(dim=-1).to(candidates.dtype)                        # (B, C)
    dist = (candidates[:, :, None, :, None] - map_points[:, None, :, None]).norm(dim=-1)   # (B, C, Nm, T, P)
    dist = dist.masked_fill(~keep[:, None, :, None, None], BOUNDARY_CLIP_M)
    near = dist.flatten(2).amin(dim=-1).clamp(max=BOUNDARY_CLIP_M) if dist.shape[2] else \
        torch.full((b, c), BOUNDARY_CLIP_M).to(candidates)
    return torch.stack([crossed, near / BOUNDARY_CLIP_M], dim=-1)


def map_inputs(map_outputs: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """The last map layer's polylines (B, Nm, P, 2) and road-boundary probabilities (B, Nm),
    detached: the swerve head's map inputs."""
    last = map_outputs[-1]
    return {"map_points": last["points"].detach(),
            "map_boundary": last["cls"].detach().sigmoid()[..., BOUNDARY_CLASS]}


class SwerveHead(_PathAgentHead):
    """Scores the sideways shifts of the chosen path (offset_paths): per candidate, the
    agents' features in its frame through a shared MLP and the maximum over agents, the
    ego features, the candidate's offset (one-hot) and its road-boundary features -> one
    logit. An untrained head (zero last layer: every logit ties, and ties keep the mode's
    path) keeps it. A shifted candidate is taken only when its logit beats the mode's own by
    more than keep_margin (logit units; 0: the highest logit; negative: a shift may score up to
    that much below the mode's own)."""

    def __init__(self, t_plan: int, num_classes: int, num_commands: int, hidden: int,
                 track_velocity: bool = False, offsets: tuple[float, ...] = SWERVE_OFFSETS_M,
                 keep_margin: float = 0.0) -> None:
        super().__init__(t_plan, num_classes, num_commands, track_velocity)
        self.offsets = tuple(offsets)
        self.keep_margin = float(keep_margin)
        self.agent = mlp(self.agent_dims + self.ego_dims, hidden, hidden)
        self.out = mlp(hidden + self.ego_dims + len(self.offsets) + 2, hidden, 1)
        nn.init.zeros_(self.out[-1].weight)
        nn.init.zeros_(self.out[-1].bias)

    def candidates(self, path: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        """(B, T, 2), (B,) -> (B, C, T, 2) the shifted paths."""
        return offset_paths(path.detach(), speed.detach(), self.offsets)

    def logits(self, path: torch.Tensor, speed: torch.Tensor, command: torch.Tensor,
               map_points: torch.Tensor, map_boundary: torch.Tensor, **agents: torch.Tensor) -> torch.Tensor:
        """The other heads' inputs (speed_profile.head_inputs; agents = agent_xy, agent_future,
        agent_velocity, agent_size, confidence, classes and, with track_velocity,
        agent_track_velocity, agent_tracked) and the map inputs (map_inputs) -> (B, C) logits."""
        return self._scored(path, speed, command, map_points, map_boundary, **agents)[1]

    def _scored(self, path: torch.Tensor, speed: torch.Tensor, command: torch.Tensor,
                map_points: torch.Tensor, map_boundary: torch.Tensor,
                **agents: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The same inputs as logits -> (candidates (B, C, T, 2), logits (B, C))."""
        cand = self.candidates(path, speed)
        bounds = boundary_features(cand, map_points.detach(), map_boundary.detach())
        return cand, self.score(cand, bounds, speed, command, **agents)

    def score(self, candidates: torch.Tensor, bounds: torch.Tensor, speed: torch.Tensor,
              command: torch.Tensor, **agents: torch.Tensor) -> torch.Tensor:
        """logits from the candidates (B, C, T, 2) and their boundary_features (B, C, 2), given
        (the fit computes both once per frame, as they do not change) -> (B, C)."""
        b, c = candidates.shape[:2]
        # every candidate as its own row: (B * C, ...)
        rows = {k: v.repeat_interleave(c, dim=0) for k, v in agents.items() if v is not None}
        h, ego = self.per_agent(self.agent, candidates.flatten(0, 1), speed.repeat_interleave(c, dim=0),
                                command.repeat_interleave(c, dim=0), **rows)         # (B C, N, H), (B C, E)
        pooled = h.amax(dim=1) if h.shape[1] else torch.zeros(b * c, h.shape[-1]).to(h)
        which = torch.eye(c).to(h)[None].expand(b, -1, -1).flatten(0, 1)             # (B C, C)
        return self.out(torch.cat([pooled, ego, which, bounds.flatten(0, 1)], dim=-1)).reshape(b, c)

    def forward(self, path: torch.Tensor, speed: torch.Tensor, command: torch.Tensor,
                map_points: torch.Tensor, map_boundary: torch.Tensor,
                **agents: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The same inputs as logits -> (the chosen candidate's path (B, T, 2), its offset (B,) m).
        Ties (an untrained head) keep the mode's path, and so does a shift whose logit is not
        keep_margin above the mode's own."""
        cand, z = self._scored(path, speed, command, map_points, map_boundary, **agents)
        best = choose(z, self.keep_margin)                                               # (B,)
        chosen = cand[torch.arange(len(best)), best]
        shift = torch.as_tensor(self.offsets, dtype=path.dtype, device=path.device)[best]
        return chosen, shift


def choose(logits: torch.Tensor, keep_margin: float = 0.0) -> torch.Tensor:
    """(B, C) logits -> (B,) the chosen candidate: the highest, where a shifted one must beat
    the mode's own (KEEP_INDEX) by more than keep_margin; ties keep."""
    bonus = (keep_margin + 1e-6) * F.one_hot(torch.tensor(KEEP_INDEX), logits.shape[1]).to(logits)
    return (logits + bonus).argmax(dim=1)


def set_keep_margin(model: nn.Module, margin: float, name: str = "the model") -> None:
    """Set a BridgeAD model's plan_swerve_keep_margin, in its configuration and its swerve
    head (a run-time choice: the weights do not depend on it). ValueError where the model
    has no swerve head or the margin is not finite."""
    if getattr(model, "swerve", None) is None:
        raise ValueError(f"a swerve keep margin ({margin}) is given, but {name} has no swerve head")
    model.config = model.config.replace(plan_swerve_keep_margin=float(margin))
    model.swerve.keep_margin = model.config.plan_swerve_keep_margin


LABEL_MARGIN_M = 0.25    # a shifted candidate is the label only when this much nearer than the mode's own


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

