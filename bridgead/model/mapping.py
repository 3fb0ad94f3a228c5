"""Online mapping: map queries with polyline anchors decoded like the detection queries.

Each map query has an anchor polyline of P points on the ground (ego frame, z = 0).
Each layer: self-attention, deformable aggregation with the polyline points as keypoints,
FFN, refinement of the points (anchor += delta) and classification among MAP_CLASSES.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from bridgead.model.config import BridgeADConfig
from bridgead.model.deformable import DeformableAggregation
from bridgead.model.layers import FFN, AttentionBlock, mlp


def initial_polylines(config: BridgeADConfig) -> torch.Tensor:
    """(Nm, P, 2) straight segments of varied offset and heading over the map range."""
    x0, y0, x1, y1 = config.map_range
    n, p = config.num_map_queries, config.map_points
    lines = []
    for i in range(n):
        offset = y0 + (y1 - y0) * (i % 10 + 0.5) / 10
        heading = (i // 10 % 3 - 1) * math.pi / 12
        xs = torch.linspace(x0, x1, p)
        ys = offset + (xs - x0) * math.tan(heading)
        lines.append(torch.stack([xs, ys.clamp(y0, y1)], dim=-1))
    return torch.stack(lines)


class MapLayer(nn.Module):
    def __init__(self, config: BridgeADConfig) -> None:
        super().__init__()
        c, p = config.embed_dims, config.map_points
        self.self_attn = AttentionBlock(c, config.num_heads, config.dropout)
        self.deformable = DeformableAggregation(c, config.num_cams, len(config.fpn_levels), p,
                                                config.num_groups, config.dropout)
        self.ffn = FFN(c, config.ffn_ratio, config.dropout)
        self.reg = mlp(c, c, p * 2)
        self.cls = mlp(c, c, config.map_classes)
        nn.init.zeros_(self.reg[-1].weight)
        nn.init.zeros_(self.reg[-1].bias)
        nn.init.constant_(self.cls[-1].bias, -4.6)

    def forward(self, feature: torch.Tensor, points: torch.Tensor, embed: torch.Tensor,
                images: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        b, n, p, _ = points.shape
        feature = self.self_attn(feature, query_pos=embed)
        keypoints = torch.cat([points, points.new_zeros(b, n, p, 1)], dim=-1)            # on the ground
        feature = self.deformable(feature, embed, keypoints, images["features"], images["intrinsics"],
                                  images["cam2ego"], images["image_wh"])
        feature = self.ffn(feature)
        points = points + self.reg(feature).view(b, n, p, 2)
        return feature, points, self.cls(feature)


class MapDecoder(nn.Module):
    """Learned map queries -> polylines (B, Nm, P, 2), class logits (B, Nm, 3) per layer, features."""

    def __init__(self, config: BridgeADConfig) -> None:
        super().__init__()
        self.anchor = nn.Parameter(initial_polylines(config))                           # (Nm, P, 2)
        self.instance_feature = nn.Parameter(torch.zeros(config.num_map_queries, config.embed_dims))
        x0, y0, x1, y1 = config.map_range
        self.register_buffer("centre", torch.tensor([(x0 + x1) / 2, (y0 + y1) / 2]), persistent=False)
        self.register_buffer("half_size", torch.tensor([(x1 - x0) / 2, (y1 - y0) / 2]), persistent=False)
        self.anchor_encoder = mlp(config.map_points * 2, config.embed_dims, config.embed_dims)
        self.layers = nn.ModuleList(MapLayer(config) for _ in range(config.num_map_layers))

    def encode(self, points: torch.Tensor) -> torch.Tensor:
        return self.anchor_encoder(((points - self.centre) / self.half_size).flatten(-2))

    def forward(self, batch: int, images: dict
                ) -> tuple[torch.Tensor, torch.Tensor, list[dict[str, torch.Tensor]]]:
        feature = self.instance_feature.unsqueeze(0).expand(batch, -1, -1)
        points = self.anchor.unsqueeze(0).expand(batch, -1, -1, -1)
        outputs = []
        for layer in self.layers:
            feature, points, cls = layer(feature, points, self.encode(points), images)
            outputs.append({"points": points, "cls": cls})
        return feature, self.encode(points), outputs
