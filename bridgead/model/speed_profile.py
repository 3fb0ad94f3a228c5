"""Learned speed profile along the chosen plan: how far the ego should get by each plan step.

Why: the planning modes are chosen by scores that, in this small model, learned a prior
over modes rather than a judgement of the scene (docs/training.md, "DAgger with the model
driving"): with a stopped car ahead the chosen mode still cruises. Winner-takes-all
training gives the mode scores one bit per frame; this head gets a dense target in every
frame instead, the distance the expert drove along its path by each step, and reads the
scene the way a car-following rule does: each detected agent's position and predicted
motion in the frame of the chosen path (how far along it, how far to the side), its
confidence and class, and the ego's speed. Everything it reads is the model's own output,
detached (no ground truth at run time, no hand-set rule): when to slow down is learned by
imitation. The plan keeps the chosen mode's path and takes the head's timing along it
(`drive_along`), the path extended straight past its end where the head drives farther.
This testbed's addition, not the paper's; `BridgeADConfig.plan_speed_head`.

Shapes: B streams, N agents, T plan steps (0.5 s apart), P = T + 1 points per agent
(now and its T predicted positions), A agent features, E ego features, H hidden.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bridgead.model.layers import mlp

EXTENSION_M = 60.0     # the path goes on straight past its last waypoint, so agents beyond it project
STILL_M = 0.5          # a path shorter than this (ego standing) points straight ahead (+x)
S_SCALE_M = 20.0       # feature scales: along the path, to the side, speeds
D_SCALE_M = 3.0
V_SCALE_MPS = 10.0
STEP_SCALE_M = 5.0     # a unit output changes a 0.5 s step by 5 m (10 m/s)
SHARPNESS = 2.0        # softplus beta: steps longer than about 1 m pass through unchanged


def step_lengths(path: torch.Tensor) -> torch.Tensor:
    """(..., T, 2) waypoints from the origin -> (..., T) length of the step into each (m)."""
    prev = torch.cat([torch.zeros_like(path[..., :1, :]), path[..., :-1, :]], dim=-2)
    return (path - prev).norm(dim=-1)


def arc_lengths(path: torch.Tensor) -> torch.Tensor:
    """(..., T, 2) waypoints from the origin -> (..., T) distance travelled along them (m)."""
    return step_lengths(path).cumsum(dim=-1)


def _polyline(path: torch.Tensor) -> torch.Tensor:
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
    line = _polyline(path)                                                              # (B, L, 2)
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


def head_inputs(path: torch.Tensor, speed: torch.Tensor, command: torch.Tensor, boxes: torch.Tensor,
                motion_offsets: torch.Tensor, motion_scores: torch.Tensor, confidence: torch.Tensor,
                classes: torch.Tensor, agent_valid: torch.Tensor | None) -> dict[str, torch.Tensor]:
    """The head's keyword inputs from the model's outputs, detached: path (B, T, 2) the
    chosen mode, speed (B,), command (B,), boxes (B, N, 9) decoded, motion_offsets
    (B, N, M, T_mot, 2), motion_scores (B, N, M), confidence and classes (B, N);
    agent_valid (B, N) bool with the same count per row (the ego's top-k), or None (all).
    Only the valid agents are kept (K of them), each with its most likely predicted path."""
    t = path.shape[1]
    best = motion_scores.detach().argmax(dim=-1)                                         # (B, N)
    idx = best[:, :, None, None, None].expand(-1, -1, 1, t, 2)
    future = motion_offsets.detach()[..., :t, :].gather(2, idx).squeeze(2) + boxes[:, :, None, :2]
    agents = {"agent_xy": boxes[..., :2], "agent_future": future, "agent_velocity": boxes[..., 7:9],
              "agent_size": boxes[..., 3:5], "confidence": confidence, "classes": classes}
    if agent_valid is not None:
        keep = agent_valid.nonzero()[:, 1].reshape(agent_valid.shape[0], -1)             # (B, K)
        agents = {k: v.gather(1, keep.reshape(*keep.shape, *([1] * (v.dim() - 2))).expand(
            *keep.shape, *v.shape[2:])) for k, v in agents.items()}
    inputs = {"path": path, "speed": speed, "command": command, **agents}
    return {k: v.detach() for k, v in inputs.items()}


def progress_loss(progress: torch.Tensor, target: torch.Tensor, valid: torch.Tensor,
                  weight: torch.Tensor | None = None) -> torch.Tensor:
    """Smooth L1 (m) between the head's progress (B, T) and the target distances (B, T)
    (the expert's: arc_lengths of its future), over the steps whose every step up to them
    is valid (B, T) (the distance is cumulative); weight (B,) per-frame factors or None."""
    valid = valid.long().cumprod(dim=-1).bool()
    w = valid.to(progress.dtype)
    if weight is not None:
        w = w * weight.to(progress.dtype).reshape(-1, 1)
    per_step = F.smooth_l1_loss(progress, target.to(progress.dtype), reduction="none")
    return (per_step * w).sum() / w.sum().clamp(min=1.0)


class _PathAgentHead(nn.Module):
    """What the heads share (speed, limit, gate, and the swerve head of model/swerve.py):
    the features of the agents in the chosen path's frame and of the ego, and a shared MLP
    applied to each agent conditioned on the ego's.
    track_velocity: each agent also gets its velocity from its displacement since the last
    frame and whether it has one (bridgead.model.displacement;
    BridgeADConfig.plan_head_track_velocity)."""

    def __init__(self, t_plan: int, num_classes: int, num_commands: int,
                 track_velocity: bool = False) -> None:
        super().__init__()
        self.t_plan = t_plan
        self.num_classes = num_classes
        self.num_commands = num_commands
        self.track_velocity = track_velocity
        self.agent_dims = 2 * (t_plan + 1) + 1 + num_classes + 2 + 2 + (3 if track_velocity else 0)
        self.ego_dims = 1 + num_commands + t_plan

    def per_agent(self, net: nn.Module, path: torch.Tensor, speed: torch.Tensor, command: torch.Tensor,
                  agent_xy: torch.Tensor, agent_future: torch.Tensor, agent_velocity: torch.Tensor,
                  agent_size: torch.Tensor, confidence: torch.Tensor, classes: torch.Tensor,
                  agent_track_velocity: torch.Tensor | None = None, agent_tracked: torch.Tensor | None = None
                  ) -> tuple[torch.Tensor, torch.Tensor]:
        """net applied to each agent's features (its path coordinates now and along its
        predicted motion, confidence, class, velocity, size, and with track_velocity its
        displacement velocity (B, N, 2) and whether it has one (B, N)) beside the ego's (speed,
        command, the path's own distances), all scaled to O(1) -> (B, N, out), and the ego
        features (B, E)."""
        path, speed = path.detach(), speed.detach()
        commands = F.one_hot(command.long(), self.num_commands).to(path)
        own = step_lengths(path)                                                         # (B, T)
        ego = torch.cat([(speed / V_SCALE_MPS)[:, None], commands, own.cumsum(dim=-1) / S_SCALE_M], dim=-1)
        points = torch.cat([agent_xy[:, :, None], agent_future], dim=2).detach()         # (B, N, P, 2)
        s, d = path_coordinates(points, path)
        agents = torch.cat([s / S_SCALE_M, d / D_SCALE_M, confidence.detach()[..., None],
                            F.one_hot(classes.long(), self.num_classes).to(path),
                            agent_velocity.detach() / V_SCALE_MPS, agent_size.detach() / 5.0], dim=-1)
        if self.track_velocity:
            if agent_track_velocity is None or agent_tracked is None:
                raise ValueError("this head reads displacement velocities: give agent_track_velocity and "
                                 "agent_tracked")
            agents = torch.cat([agents, agent_track_velocity.detach() / V_SCALE_MPS,
                                agent_tracked.detach()[..., None].to(path)], dim=-1)
        b, n = agent_xy.shape[:2]
        return net(torch.cat([agents, ego[:, None].expand(b, n, -1)], dim=-1)), ego


class SpeedProfileHead(_PathAgentHead):
    """The distance (m) the ego should have driven along the chosen path by each plan step,
    from the agents in that path's frame (a shared MLP per agent, conditioned on the ego
    features, then the maximum over agents) and the ego features (speed, command, the
    path's own progress). Each step's increment is softplus(own step + 5 m x z): the
    distance never decreases, and an untrained head (z = 0, zero-initialised last layer)
    keeps the path's own timing, so it learns departures from the mode's speed. (A
    factor of the path's progress capped at 1 saturated instead: measured, the frames
    where the chosen mode is slower than the expert drove it to 1 and it never came back.)"""

    def __init__(self, t_plan: int, num_classes: int, num_commands: int, hidden: int,
                 track_velocity: bool = False) -> None:
        super().__init__(t_plan, num_classes, num_commands, track_velocity)
        self.agent = mlp(self.agent_dims + self.ego_dims, hidden, hidden)
        self.out = mlp(hidden + self.ego_dims, hidden, t_plan)
        nn.init.zeros_(self.out[-1].weight)          # starts as the path's own distances
        nn.init.zeros_(self.out[-1].bias)

    def forward(self, path: torch.Tensor, speed: torch.Tensor, command: torch.Tensor,
                agent_xy: torch.Tensor, agent_future: torch.Tensor, agent_velocity: torch.Tensor,
                agent_size: torch.Tensor, confidence: torch.Tensor, classes: torch.Tensor,
                agent_valid: torch.Tensor | None = None, agent_track_velocity: torch.Tensor | None = None,
                agent_tracked: torch.Tensor | None = None) -> torch.Tensor:
        """path (B, T, 2) chosen plan; speed (B,) m/s; command (B,); agent_xy (B, N, 2);
        agent_future (B, N, T, 2) predicted centres; agent_velocity (B, N, 2) m/s;
        agent_size (B, N, 2) length, width; confidence (B, N); classes (B, N);
        agent_valid (B, N) bool or None (all); agent_track_velocity (B, N, 2) m/s and
        agent_tracked (B, N), read only by a head built with track_velocity
        -> progress (B, T) m, non-decreasing.
        (head_inputs builds these from the model's outputs.)"""
        h, ego = self.per_agent(self.agent, path, speed, command, agent_xy, agent_future, agent_velocity,
                                agent_size, confidence, classes, agent_track_velocity,
                                agent_tracked)                                           # (B, N, H)
        if agent_valid is not None:
            h = h.masked_fill(~agent_valid[..., None], float("-inf"))
        pooled = h.amax(dim=1)
        pooled = torch.where(torch.isfinite(pooled), pooled, torch.zeros_like(pooled))   # no agent: zeros
        z = self.out(torch.cat([pooled, ego], dim=-1))                                   # (B, T)
        return F.softplus(step_lengths(path.detach()) + STEP_SCALE_M * z, beta=SHARPNESS).cumsum(dim=-1)


LIMIT_SCALE_M = 5.0      # a unit of the limit head's output is 5 m of allowed distance
LIMIT_START = 20.0       # an untrained limit is 5 m x softplus(20) = 100 m: nothing is held back


class ClearanceLimitHead(_PathAgentHead):
    """The limit head: for each detected agent, how far (m) along the chosen path the
    ego may be at each plan step on account of that agent; the limit is the least over the
    agents (held back at earlier steps by later ones, so it never decreases), +inf with
    none. Its structure is that of its target (speed_targets: the expert's distance capped
    by the first agent blocking the path): no agent, no limit. Why not a second
    SpeedProfileHead on that target (measured, docs/training.md "Clearance-capped
    targets"): it braked more, but learnt to slow down at left turns with nothing in the
    way (in the data oncoming traffic often blocks a left turn's path): an empty junction
    of campaigns/ncap.yaml lost a quarter of its progress. The limit head is fitted only
    where the cap binds, and elsewhere only kept from falling short (limit_loss).
    A shared MLP per agent, conditioned on the ego features, outputs 5 m x softplus(z +
    LIMIT_START) per step; its last layer starts at zero, so every limit starts at 100 m
    (and weight decay pulls it back there)."""

    def __init__(self, t_plan: int, num_classes: int, num_commands: int, hidden: int,
                 track_velocity: bool = False) -> None:
        super().__init__(t_plan, num_classes, num_commands, track_velocity)
        self.agent = mlp(self.agent_dims + self.ego_dims, hidden, t_plan)
        nn.init.zeros_(self.agent[-1].weight)        # starts at 100 m, and weight decay pulls back there
        nn.init.zeros_(self.agent[-1].bias)

    def forward(self, path: torch.Tensor, speed: torch.Tensor, command: torch.Tensor,
                agent_xy: torch.Tensor, agent_future: torch.Tensor, agent_velocity: torch.Tensor,
                agent_size: torch.Tensor, confidence: torch.Tensor, classes: torch.Tensor,
                agent_valid: torch.Tensor | None = None, agent_track_velocity: torch.Tensor | None = None,
                agent_tracked: torch.Tensor | None = None) -> torch.Tensor:
        """The same inputs as SpeedProfileHead -> limit (B, T) m, non-decreasing, +inf
        where no (valid) agent is given."""
        z, _ = self.per_agent(self.agent, path, speed, command, agent_xy, agent_future, agent_velocity,
                              agent_size, confidence, classes, agent_track_velocity,
                              agent_tracked)                                             # (B, N, T)
        b, n = agent_xy.shape[:2]
        limit = LIMIT_SCALE_M * F.softplus(z + LIMIT_START)
        if agent_valid is not None:
            limit = limit.masked_fill(~agent_valid[..., None], float("inf"))
        least = limit.amin(dim=1) if n else torch.full((b, self.t_plan), float("inf")).to(path)   # (B, T)
        return least.flip(-1).cummin(dim=-1).values.flip(-1)


def limit_loss(limit: torch.Tensor, capped: torch.Tensor, expert: torch.Tensor,
               valid: torch.Tensor) -> torch.Tensor:
    """The limit head's loss (m): limit (B, T) from ClearanceLimitHead, capped and expert
    (B, T) the two targets (speed_targets), valid (B, T) as in progress_loss. Where the cap
    binds (capped more than 0.5 m short of expert), smooth L1 of the limit against the
    capped target; elsewhere only a limit short of the capped target is penalised, so
    nothing teaches it to brake where the path is clear."""
    binding = capped < expert - 0.5
    error = torch.where(binding, limit - capped, F.relu(capped - limit))
    finite = torch.where(torch.isfinite(error), error, torch.zeros_like(error))      # no agent: no term
    return progress_loss(finite, torch.zeros_like(finite), valid)


def drive_along(path: torch.Tensor, progress: torch.Tensor) -> torch.Tensor:
    """The chosen path (B, T, 2) driven at the head's distances (B, T): its points at
    those distances, the path extended straight past its end where they go farther.

    Why not only ever slow the mode down: the modes' speed follows the current speed (the
    cruising prior), so a plan that may only be slowed never speeds back up after a
    slowdown; measured on campaigns/ncap.yaml, capping the head's distance at the mode's
    left progress on the control runs at 0.87, letting it drive on gave 0.96."""
    return retime(_polyline(path)[:, 1:], progress)


STOP_GAP_M = 1.0         # the gate head stops the ego's front this far short of a blocking agent
GATE_THRESHOLD = 0.5     # an agent blocks when the gate head's probability reaches this


class BlockingGateHead(_PathAgentHead):
    """The gate head, in the limit head's place (`plan_limit_gate`): for each detected agent
    the probability that it blocks the chosen path (a shared MLP per agent, the same
    features), and where it does (probability >= GATE_THRESHOLD) the limit is the distance
    along the path at which the ego's front stops STOP_GAP_M short of the agent's near end,
    taken as standing (its current position; the least over blocking agents, +inf with
    none). Why: the limit head must learn the stopping distance itself through the minimum
    over agents, and measured offline (held-out dagger5 frames, at 3 s) it sat 10 m above
    its target where that binds while braking without cause in a quarter of the other
    frames; this classifier of which detection blocks, with the stop geometry given, sat
    6.4 m off and braked without cause in 2.6 % (docs/training.md, "The gate head").
    Trained with gate_labels and a binary cross-entropy (bridgead.training.speed_head)."""

    def __init__(self, t_plan: int, num_classes: int, num_commands: int, hidden: int,
                 track_velocity: bool = False) -> None:
        super().__init__(t_plan, num_classes, num_commands, track_velocity)
        self.agent = mlp(self.agent_dims + self.ego_dims, hidden, 1)

    def logits(self, path: torch.Tensor, speed: torch.Tensor, command: torch.Tensor,
               agent_xy: torch.Tensor, agent_future: torch.Tensor, agent_velocity: torch.Tensor,
               agent_size: torch.Tensor, confidence: torch.Tensor, classes: torch.Tensor,
               agent_valid: torch.Tensor | None = None, agent_track_velocity: torch.Tensor | None = None,
               agent_tracked: torch.Tensor | None = None) -> torch.Tensor:
        """The same inputs as SpeedProfileHead -> (B, N) blocking logits."""
        z, _ = self.per_agent(self.agent, path, speed, command, agent_xy, agent_future, agent_velocity,
                              agent_size, confidence, classes, agent_track_velocity, agent_tracked)
        return z[..., 0]

    def forward(self, path: torch.Tensor, agent_xy: torch.Tensor, agent_size: torch.Tensor,
                agent_valid: torch.Tensor | None = None, **inputs: torch.Tensor) -> torch.Tensor:
        """The same inputs as SpeedProfileHead -> limit (B, T) m, +inf where no (valid) agent blocks."""
        blocks = torch.sigmoid(self.logits(path, agent_xy=agent_xy, agent_size=agent_size, **inputs)) \
            >= GATE_THRESHOLD
        if agent_valid is not None:
            blocks = blocks & agent_valid
        stop = standing_stop_distance(path, agent_xy, agent_size)                           # (B, N)
        least = torch.where(blocks, stop, torch.full_like(stop, float("inf"))).amin(dim=1) \
            if agent_xy.shape[1] else torch.full(path.shape[:1], float("inf")).to(path)     # (B,)
        return least[:, None].expand(-1, self.t_plan).clone()


def standing_stop_distance(path: torch.Tensor, agent_xy: torch.Tensor, agent_size: torch.Tensor,
                           front_m: float = 3.65) -> torch.Tensor:
    """path (B, T, 2), agent_xy (B, N, 2), agent_size (B, N, 2) -> (B, N) how far (m, >= 0)
    the ego's rear axle may go along the path before its front (front_m ahead of the
    axle) comes within STOP_GAP_M of the agent's near end, the agent standing."""
    s, _ = path_coordinates(agent_xy.detach()[:, :, None], path.detach())
    return (s[..., 0] - agent_size.detach()[..., 0] / 2.0 - front_m - STOP_GAP_M).clamp(min=0.0)


def gate_labels(stop: torch.Tensor, capped: torch.Tensor, expert: torch.Tensor, valid: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """The gate head's targets: stop (B, N) standing_stop_distance of each agent, capped and
    expert (B, T) the targets (speed_targets), valid (B, T) -> (labels, weights), each
    (B, N). At the last step, where the cap binds (more than 0.5 m short of the expert's
    distance), an agent whose stop distance is within 3 m of the capped distance blocks
    (label 1); an agent that would stop the ego more than 2.5 m short of the capped
    distance (the expert's where nothing binds) and explains nothing does not (label 0);
    the others (beyond where the ego gets to) carry no weight: stopping for them changes
    nothing."""
    ok = valid.all(dim=-1)[:, None]
    cap, exp = capped[:, -1:], expert[:, -1:]
    explains = ok & (cap < exp - 0.5) & ((stop - cap).abs() < 3.0)
    false_blocker = ok & (stop < cap - 2.5) & ~explains
    return explains.to(stop.dtype), (explains | false_blocker).to(stop.dtype)
