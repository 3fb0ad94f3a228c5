"""The gate head: which detected agent blocks the chosen path; the ego stops short of it.

For each detected agent, the probability that it blocks the path (a shared MLP per agent
on the features every head reads, path_frame.AgentEncoder); where it does (probability >=
GATE_THRESHOLD) the ego's distance along the path is limited to where its front stops
STOP_GAP_M short of the agent's near end, the agent taken as standing (the least over
blocking agents, +inf with none). The plan drives at the lesser of the speed head's
distance and this limit (bridgead.heads.stage). Why a classifier with the stop geometry
given rather than a learned limit: measured offline (held-out dagger5 frames, at 3 s) the
learned limit sat 10 m above its target where that binds and braked without cause in a
quarter of the other frames; the gate sat 6.4 m off and braked without cause in 2.6 %
(docs/training.md, "The gate head"). Fitted with gate_labels and a binary cross-entropy
(bridgead.training.speed_head).
"""

from __future__ import annotations

import torch
from torch import nn

from bridgead.heads.inputs import HeadInputs
from bridgead.heads.path_frame import AgentEncoder, path_coordinates
from bridgead.model.layers import mlp

STOP_GAP_M = 1.0         # the ego's front stops this far short of a blocking agent
GATE_THRESHOLD = 0.5     # an agent blocks when the gate head's probability reaches this
EGO_FRONT_M = 3.65       # the ego's front ahead of its rear axle


class GateHead(nn.Module):
    def __init__(self, encoder: AgentEncoder, hidden: int) -> None:
        super().__init__()
        self.encoder = encoder
        self.agent = mlp(encoder.agent_dims + encoder.ego_dims, hidden, 1)

    def logits(self, inputs: HeadInputs) -> torch.Tensor:
        """-> (B, N) blocking logits."""
        features, _ = self.encoder(inputs)
        return self.agent(features)[..., 0]

    def forward(self, inputs: HeadInputs) -> torch.Tensor:
        """-> limit (B, T) m along inputs.path, +inf where no (valid) agent blocks."""
        blocks = torch.sigmoid(self.logits(inputs)) >= GATE_THRESHOLD
        if inputs.agent_valid is not None:
            blocks = blocks & inputs.agent_valid
        path, agent_xy = inputs.path, inputs.agent_xy
        stop = standing_stop_distance(path, agent_xy, inputs.agent_size)                   # (B, N)
        least = torch.where(blocks, stop, torch.full_like(stop, float("inf"))).amin(dim=1) \
            if agent_xy.shape[1] else torch.full(path.shape[:1], float("inf")).to(path)     # (B,)
        return least[:, None].expand(-1, self.encoder.t_plan).clone()


def standing_stop_distance(path: torch.Tensor, agent_xy: torch.Tensor, agent_size: torch.Tensor,
                           front_m: float = EGO_FRONT_M) -> torch.Tensor:
    """path (B, T, 2), agent_xy (B, N, 2), agent_size (B, N, 2) -> (B, N) how far (m, >= 0)
    the ego's rear axle may go along the path before its front (front_m ahead of the
    axle) comes within STOP_GAP_M of the agent's near end, the agent standing."""
    s, _ = path_coordinates(agent_xy.detach()[:, :, None], path.detach())
    return (s[..., 0] - agent_size.detach()[..., 0] / 2.0 - front_m - STOP_GAP_M).clamp(min=0.0)
