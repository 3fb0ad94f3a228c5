"""The chosen path's frame, shared by every head: distances along a path, an agent's
coordinates in its frame, driving a path at given distances, and the agent and ego
features all heads read (AgentEncoder).

Shapes: B streams, N agents, T plan steps, P points per agent.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bridgead.heads.inputs import HeadInputs

EXTENSION_M = 60.0     # the path goes on straight past its last waypoint, so agents beyond it project
STILL_M = 0.5          # a path shorter than this (ego standing) points straight ahead (+x)
S_SCALE_M = 20.0       # feature scales: along the path, to the side, speeds
D_SCALE_M = 3.0
V_SCALE_MPS = 10.0


def step_lengths(path: torch.Tensor) -> torch.Tensor:
    """(..., T, 2) waypoints from the origin -> (..., T) length of the step into each (m)."""
    prev = torch.cat([torch.zeros_like(path[..., :1, :]), path[..., :-1, :]], dim=-2)
    return (path - prev).norm(dim=-1)


def arc_lengths(path: torch.Tensor) -> torch.Tensor:
    """(..., T, 2) waypoints from the origin -> (..., T) distance travelled along them (m)."""
    return step_lengths(path).cumsum(dim=-1)


def extended_polyline(path: torch.Tensor) -> torch.Tensor:
    """(B, T, 2) -> (B, T + 2, 2): the origin, the waypoints, and a straight extension
    along the last step (the line from the origin to the end when the last step is
    shorter than STILL_M, +x when that is too)."""
    end = path[:, -1]
    last = end - path[:, -2] if path.shape[1] > 1 else end
    chord = end.norm(dim=-1, keepdim=True)
    step = last.norm(dim=-1, keepdim=True)
    ahead = torch.zeros_like(end)
    ahead[:, 0] = 1.0
    direction = torch.where(chord > STILL_M, end / chord.clamp(min=STILL_M), ahead)
    direction = torch.where(step > STILL_M, last / step.clamp(min=STILL_M), direction)
    origin = torch.zeros_like(path[:, :1])
    return torch.cat([origin, path, (end + EXTENSION_M * direction)[:, None]], dim=1)


def path_coordinates(points: torch.Tensor, path: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """points (B, N, P, 2) and path (B, T, 2) in the ego frame -> (s, d), each (B, N, P):
    the distance along the path (from the ego, extended straight past its end) of each
    point's nearest path point, and its signed distance to the side (left positive)."""
    line = extended_polyline(path)                                                      # (B, L, 2)
    a, b = line[:, :-1], line[:, 1:]                                                    # (B, S, 2)
    seg = b - a
    seg_len = seg.norm(dim=-1).clamp(min=1e-6)                                          # (B, S)
    start_s = torch.cat([torch.zeros_like(seg_len[:, :1]), seg_len.cumsum(dim=-1)[:, :-1]], dim=-1)
    rel = points[:, :, :, None] - a[:, None, None]                                      # (B, N, P, S, 2)
    unit = seg / seg_len[..., None]
    along = (rel * unit[:, None, None]).sum(dim=-1).clamp(min=0.0)
    along = torch.minimum(along, seg_len[:, None, None])
    nearest = a[:, None, None] + along[..., None] * unit[:, None, None]
    dist = (points[:, :, :, None] - nearest).norm(dim=-1)                              # (B, N, P, S)
    best = dist.argmin(dim=-1, keepdim=True)
    s = (start_s[:, None, None] + along).gather(-1, best).squeeze(-1)
    cross = unit[:, None, None, :, 0] * rel[..., 1] - unit[:, None, None, :, 1] * rel[..., 0]
    d = cross.gather(-1, best).squeeze(-1)
    return s, d


def retime(path: torch.Tensor, progress: torch.Tensor) -> torch.Tensor:
    """path (B, T, 2) from the origin, progress (B, T) distances (m) along it, at most its
    length -> (B, T, 2) the points of the path at those distances (its shape kept)."""
    line = torch.cat([torch.zeros_like(path[:, :1]), path], dim=1)                     # (B, T + 1, 2)
    cum = torch.cat([torch.zeros_like(progress[:, :1]), arc_lengths(path)], dim=1)     # (B, T + 1)
    target = torch.minimum(progress, cum[:, -1:])
    seg = torch.searchsorted(cum.contiguous(), target.contiguous(), right=True).clamp(1, path.shape[1])
    lo, hi = cum.gather(1, seg - 1), cum.gather(1, seg)
    frac = ((target - lo) / (hi - lo).clamp(min=1e-6)).clamp(0.0, 1.0)[..., None]
    idx = seg[..., None].expand(-1, -1, 2)
    return line.gather(1, idx - 1) + frac * (line.gather(1, idx) - line.gather(1, idx - 1))


def drive_along(path: torch.Tensor, progress: torch.Tensor) -> torch.Tensor:
    """The chosen path (B, T, 2) driven at the heads' distances (B, T): its points at
    those distances, the path extended straight past its end where they go farther.

    Why not only ever slow the mode down: the modes' speed follows the current speed (the
    cruising prior), so a plan that may only be slowed never speeds back up after a
    slowdown; measured on campaigns/ncap.yaml, capping the head's distance at the mode's
    left progress on the control runs at 0.87, letting it drive on gave 0.96."""
    return retime(extended_polyline(path)[:, 1:], progress)


class AgentEncoder(nn.Module):
    """The features every head reads, all scaled to O(1): per agent, its path coordinates
    now and along its predicted motion, confidence, class, velocity, size and (with
    track_velocity) its displacement velocity and whether it has one; per stream, the ego's
    speed, command and the path's own distances. No parameters: each head applies its own
    MLP to `agents` (the ego features beside each agent's)."""

    def __init__(self, t_plan: int, num_classes: int, num_commands: int,
                 track_velocity: bool = False) -> None:
        super().__init__()
        self.t_plan = t_plan
        self.num_classes = num_classes
        self.num_commands = num_commands
        self.track_velocity = track_velocity
        self.agent_dims = 2 * (t_plan + 1) + 1 + num_classes + 2 + 2 + (3 if track_velocity else 0)
        self.ego_dims = 1 + num_commands + t_plan

    def forward(self, inputs: HeadInputs) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (per-agent features with the ego's beside them (B, N, agent_dims + ego_dims),
        ego features (B, ego_dims)), in the frame of inputs.path."""
        path, speed = inputs.path.detach(), inputs.speed.detach()
        commands = F.one_hot(inputs.command.long(), self.num_commands).to(path)
        own = step_lengths(path)                                                         # (B, T)
        ego = torch.cat([(speed / V_SCALE_MPS)[:, None], commands, own.cumsum(dim=-1) / S_SCALE_M], dim=-1)
        points = torch.cat([inputs.agent_xy[:, :, None], inputs.agent_future], dim=2).detach()  # (B, N, P, 2)
        s, d = path_coordinates(points, path)
        agents = torch.cat([s / S_SCALE_M, d / D_SCALE_M, inputs.confidence.detach()[..., None],
                            F.one_hot(inputs.classes.long(), self.num_classes).to(path),
                            inputs.agent_velocity.detach() / V_SCALE_MPS, inputs.agent_size.detach() / 5.0],
                           dim=-1)
        if self.track_velocity:
            if inputs.agent_track_velocity is None or inputs.agent_tracked is None:
                raise ValueError("these heads read displacement velocities: give agent_track_velocity and "
                                 "agent_tracked")
            agents = torch.cat([agents, inputs.agent_track_velocity.detach() / V_SCALE_MPS,
                                inputs.agent_tracked.detach()[..., None].to(path)], dim=-1)
        b, n = inputs.agent_xy.shape[:2]
        return torch.cat([agents, ego[:, None].expand(b, n, -1)], dim=-1), ego
