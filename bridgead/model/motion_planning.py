"""History-enhanced motion prediction and planning (paper Sec. 3.3) and Mot2Det fusion (Sec. 3.2).

Shapes: B streams, N agents, Nm map queries, M motion modes, T_mot motion steps, Mp =
plan_modes x num_commands planning queries, T_plan planning steps, K memory entries, C.

- Mot2DetFusion: Q_obj (B, N, C) cross-attends Q_m2d (B, N, K, C), then refines boxes.
- AgentInteraction: agent-agent self-attention over [objects; ego], agent-map cross-attention.
- MotionModule: Q_mot (B, N, M, T_mot, C) from the object queries; steps < T_m2m cross-attend
  Q_m2m (B, N, M, T_m2m, K, C) step by step; step-level then mode-level self-attention.
- PlanningModule: Q_plan (B, Mp, T_plan, C) from the ego query; steps < T_p2p cross-attend
  Q_p2p; step- and mode-level self-attention; step-level Mot2Plan: plan step t attends to
  every agent's step-t motion query of its best mode.
"""

from __future__ import annotations

import torch
from torch import nn

from bridgead.model.config import BridgeADConfig
from bridgead.model.detection import RefineHead
from bridgead.model.layers import FFN, AttentionBlock, mlp


class Mot2DetFusion(nn.Module):
    def __init__(self, config: BridgeADConfig) -> None:
        super().__init__()
        c = config.embed_dims
        self.age_embed = nn.Parameter(torch.zeros(max(config.memory_frames, 1), c))
        self.cross = AttentionBlock(c, config.num_heads, config.dropout)
        self.ffn = FFN(c, config.ffn_ratio, config.dropout)
        self.refine = RefineHead(c, config.num_classes)

    def forward(self, feature: torch.Tensor, anchor: torch.Tensor, anchor_embed: torch.Tensor,
                m2d: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """feature (B, N, C), anchor (B, N, 11), m2d (B, N, K, C), valid (B, N, K)."""
        q = feature.unsqueeze(2)                                                         # (B, N, 1, C)
        out = self.cross(q, m2d, anchor_embed.unsqueeze(2), self.age_embed, key_valid=valid).squeeze(2)
        out = self.ffn(out)
        anchor, cls = self.refine(out, anchor)
        return out, anchor, cls


class AgentInteraction(nn.Module):
    """One layer of agent-agent and agent-map attention and an FFN on [objects; ego] (B, N + 1, C)."""

    def __init__(self, config: BridgeADConfig) -> None:
        super().__init__()
        c = config.embed_dims
        self.agent_agent = AttentionBlock(c, config.num_heads, config.dropout)
        self.agent_map = AttentionBlock(c, config.num_heads, config.dropout)
        self.ffn = FFN(c, config.ffn_ratio, config.dropout)

    def forward(self, agents: torch.Tensor, agent_pos: torch.Tensor, map_feature: torch.Tensor,
                map_pos: torch.Tensor, agent_valid: torch.Tensor | None = None) -> torch.Tensor:
        """agent_valid (B, N + 1) bool: which agents may be attended to (None: all)."""
        agents = self.agent_agent(agents, query_pos=agent_pos, key_valid=agent_valid)
        agents = self.agent_map(agents, map_feature, agent_pos, map_pos)
        return self.ffn(agents)


class MultiStepBlock(nn.Module):
    """History cross-attention on the first `t_hist` steps, then step- and mode-level self-attention.

    queries (..., M, T, C); history (..., M, t_hist, K, C); history_valid broadcastable to
    (..., M, t_hist, K). Switches: use_history, step_self_attn, mode_self_attn.
    """

    def __init__(self, config: BridgeADConfig, t_hist: int, use_history: bool) -> None:
        super().__init__()
        c = config.embed_dims
        self.t_hist = t_hist
        self.history = AttentionBlock(c, config.num_heads, config.dropout) if use_history else None
        self.age_embed = nn.Parameter(torch.zeros(max(config.memory_frames, 1), c)) if use_history else None
        heads, drop = config.num_heads, config.dropout
        self.step_attn = AttentionBlock(c, heads, drop) if config.step_self_attn else None
        self.mode_attn = AttentionBlock(c, heads, drop) if config.mode_self_attn else None
        self.ffn = FFN(c, config.ffn_ratio, config.dropout)

    def forward(self, q: torch.Tensor, step_pos: torch.Tensor, history: torch.Tensor | None,
                history_valid: torch.Tensor | None) -> torch.Tensor:
        if self.history is not None and history is not None and history.shape[-2] > 0:
            t = self.t_hist
            head = q[..., :t, :].unsqueeze(-2)                                           # (..., M, t, 1, C)
            valid = history_valid.expand(*history.shape[:-1])
            head = self.history(head, history, step_pos[:t, None], self.age_embed[:history.shape[-2]],
                                key_valid=valid).squeeze(-2)
            q = torch.cat([head, q[..., t:, :]], dim=-2)
        if self.step_attn is not None:
            q = self.step_attn(q, query_pos=step_pos)                                    # over T
        if self.mode_attn is not None:
            q = self.mode_attn(q.transpose(-2, -3)).transpose(-2, -3)                    # over M
        return self.ffn(q)


class TrajectoryHead(nn.Module):
    """Multi-step queries (..., M, T, C) -> offsets (..., M, T, 2) (cumulated steps), scores (..., M)."""

    def __init__(self, dims: int) -> None:
        super().__init__()
        self.step = mlp(dims, dims, 2)
        self.score = mlp(dims, dims, 1)

    def forward(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.step(q).cumsum(dim=-2), self.score(q.mean(dim=-2)).squeeze(-1)


class MotionModule(nn.Module):
    def __init__(self, config: BridgeADConfig) -> None:
        super().__init__()
        c = config.embed_dims
        self.mode_embed = nn.Parameter(torch.randn(config.motion_modes, c) * 0.1)
        self.step_embed = nn.Parameter(torch.randn(config.t_mot, c) * 0.1)
        self.init = nn.Linear(c, c)
        self.block = MultiStepBlock(config, config.t_m2m, config.his_mot)
        self.head = TrajectoryHead(c)

    def forward(self, agents: torch.Tensor, m2m: torch.Tensor | None, valid: torch.Tensor | None
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """agents (B, N, C); m2m (B, N, M, T_m2m, K, C); valid (B, N, K).
        Returns Q_mot (B, N, M, T_mot, C), offsets (B, N, M, T_mot, 2), scores (B, N, M)."""
        q = (self.init(agents)[:, :, None, None] + self.mode_embed[:, None] + self.step_embed)
        hv = None if valid is None else valid[:, :, None, None, :]
        q = self.block(q, self.step_embed, m2m, hv)
        offsets, scores = self.head(q)
        return q, offsets, scores


class PlanningModule(nn.Module):
    def __init__(self, config: BridgeADConfig) -> None:
        super().__init__()
        c = config.embed_dims
        self.t_plan = config.t_plan
        self.mode_embed = nn.Parameter(torch.randn(config.num_plan_queries, c) * 0.1)
        self.step_embed = nn.Parameter(torch.randn(config.t_plan, c) * 0.1)
        self.init = nn.Linear(c, c)
        self.block = MultiStepBlock(config, config.t_p2p, config.his_plan)
        self.mot2plan = AttentionBlock(c, config.num_heads, config.dropout) if config.mot2plan else None
        self.ffn = FFN(c, config.ffn_ratio, config.dropout) if config.mot2plan else None
        self.head = TrajectoryHead(c)

    def forward(self, ego: torch.Tensor, p2p: torch.Tensor | None, p2p_valid: torch.Tensor | None,
                motion_q: torch.Tensor, motion_scores: torch.Tensor, agent_pos: torch.Tensor,
                agent_valid: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """ego (B, C); p2p (B, Mp, T_p2p, K, C), p2p_valid (B, K); motion_q (B, N, M, T_mot, C),
        motion_scores (B, N, M), agent_pos (B, N, C); agent_valid (B, N) bool or None (all).
        Returns Q_plan (B, Mp, T_plan, C), waypoints (B, Mp, T_plan, 2), scores (B, Mp)."""
        q = self.init(ego)[:, None, None] + self.mode_embed[:, None] + self.step_embed   # (B, Mp, Tp, C)
        hv = None if p2p_valid is None else p2p_valid[:, None, None, :]
        q = self.block(q, self.step_embed, p2p, hv)
        if self.mot2plan is not None:
            b, n, m, _, c = motion_q.shape
            # (B, N): SelectWithScore
            best = motion_scores.argmax(dim=-1)
            q_star = motion_q.gather(2, best[:, :, None, None, None].expand(-1, -1, 1, self.t_plan, c))
            q_star = q_star.squeeze(2).transpose(1, 2)                                   # (B, Tp, N, C)
            plan_t = q.transpose(1, 2)                                                   # (B, Tp, Mp, C)
            valid = None if agent_valid is None else agent_valid[:, None]                # (B, 1, N)
            plan_t = self.mot2plan(plan_t, q_star, key_pos=agent_pos[:, None], key_valid=valid)  # step t: t
            q = self.ffn(plan_t.transpose(1, 2))
        waypoints, scores = self.head(q)
        return q, waypoints, scores
