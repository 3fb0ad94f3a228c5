"""The speed head: how far the ego should get along the chosen path by each plan step.

Why: the planning modes are chosen by scores that, in this small model, learned a prior
over modes rather than a judgement of the scene (docs/training.md, "DAgger with the model
driving"): with a stopped car ahead the chosen mode still cruises. Winner-takes-all
training gives the mode scores one bit per frame; this head gets a dense target in every
frame instead, the distance the expert drove along its path by each step, and reads the
scene the way a car-following rule does: each detected agent's position and predicted
motion in the frame of the chosen path, its confidence and class, and the ego's speed
(path_frame.AgentEncoder). Everything it reads is the model's own output, detached: when
to slow down is learned by imitation. The plan keeps the path and takes the head's
timing along it (path_frame.drive_along). Fitted by bridgead.training.speed_head.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bridgead.heads.inputs import HeadInputs
from bridgead.heads.path_frame import AgentEncoder, step_lengths
from bridgead.model.layers import mlp

STEP_SCALE_M = 5.0     # a unit output changes a 0.5 s step by 5 m (10 m/s)
SHARPNESS = 2.0        # softplus beta: steps longer than about 1 m pass through unchanged


class SpeedHead(nn.Module):
    """The distance (m) the ego should have driven along the path by each plan step, from
    the agents in its frame (a shared MLP per agent, conditioned on the ego features, then
    the maximum over agents) and the ego features. Each step's increment is
    softplus(own step + 5 m x z): the distance never decreases, and an untrained head (z = 0,
    zero-initialised last layer) keeps the path's own timing, so it learns departures from
    the mode's speed. (A factor of the path's progress capped at 1 saturated instead:
    measured, the frames where the chosen mode is slower than the expert drove it to 1 and
    it never came back.)"""

    def __init__(self, encoder: AgentEncoder, hidden: int) -> None:
        super().__init__()
        self.encoder = encoder
        self.agent = mlp(encoder.agent_dims + encoder.ego_dims, hidden, hidden)
        self.out = mlp(hidden + encoder.ego_dims, hidden, encoder.t_plan)
        nn.init.zeros_(self.out[-1].weight)          # starts as the path's own distances
        nn.init.zeros_(self.out[-1].bias)

    def forward(self, inputs: HeadInputs) -> torch.Tensor:
        """-> progress (B, T) m along inputs.path, non-decreasing (agent_valid: the agents read)."""
        features, ego = self.encoder(inputs)
        h = self.agent(features)                                                         # (B, N, H)
        if inputs.agent_valid is not None:
            h = h.masked_fill(~inputs.agent_valid[..., None], float("-inf"))
        pooled = h.amax(dim=1)
        pooled = torch.where(torch.isfinite(pooled), pooled, torch.zeros_like(pooled))   # no agent: zeros
        z = self.out(torch.cat([pooled, ego], dim=-1))                                   # (B, T)
        own = step_lengths(inputs.path.detach())
        return F.softplus(own + STEP_SCALE_M * z, beta=SHARPNESS).cumsum(dim=-1)
