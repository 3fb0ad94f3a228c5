"""Sparse 3D detection decoder (Sparse4D / SparseDrive style).

Each layer: temporal cross-attention to the propagated instances (skipped on a stream's
first frame), self-attention among the object queries, deformable aggregation of image
features at the anchor's keypoints, FFN, then box refinement (anchor += delta) and
classification. Shapes: B streams, N queries, Nt propagated instances, C channels.
"""

from __future__ import annotations

import torch
from torch import nn

from bridgead.model import geometry as geo
from bridgead.model.config import BridgeADConfig
from bridgead.model.deformable import BoxKeypoints, DeformableAggregation
from bridgead.model.layers import FFN, AttentionBlock, mlp


class AnchorEncoder(nn.Module):
    """(B, N, 11) anchor -> (B, N, C): position, size, yaw and velocity embedded and summed."""

    def __init__(self, dims: int) -> None:
        super().__init__()
        self.pos = mlp(3, dims, dims)
        self.size = mlp(3, dims, dims)
        self.yaw = mlp(2, dims, dims)
        self.vel = mlp(3, dims, dims)

    def forward(self, anchor: torch.Tensor) -> torch.Tensor:
        return (self.pos(anchor[..., geo.X:geo.Z + 1])
                + self.size(anchor[..., geo.LOG_L:geo.LOG_H + 1])
                + self.yaw(anchor[..., geo.SIN_YAW:geo.COS_YAW + 1])
                + self.vel(anchor[..., geo.VX:geo.VZ + 1]))


class RefineHead(nn.Module):
    """Instance feature -> anchor delta (B, N, 11) and class logits (B, N, classes)."""

    def __init__(self, dims: int, num_classes: int) -> None:
        super().__init__()
        self.reg = mlp(dims, dims, geo.ANCHOR_DIMS)
        self.cls = mlp(dims, dims, num_classes)
        nn.init.constant_(self.cls[-1].bias, -4.6)  # focal-loss prior 0.01
        nn.init.zeros_(self.reg[-1].weight)
        nn.init.zeros_(self.reg[-1].bias)

    def forward(self, feature: torch.Tensor, anchor: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return anchor + self.reg(feature), self.cls(feature)


class DetectionLayer(nn.Module):
    def __init__(self, config: BridgeADConfig, temporal: bool) -> None:
        super().__init__()
        c = config.embed_dims
        self.temporal = AttentionBlock(c, config.num_heads, config.dropout) if temporal else None
        self.self_attn = AttentionBlock(c, config.num_heads, config.dropout)
        self.keypoints = BoxKeypoints(c, config.num_learned_keypoints)
        self.deformable = DeformableAggregation(c, config.num_cams, len(config.fpn_levels),
                                                self.keypoints.num_points, config.num_groups, config.dropout)
        self.ffn = FFN(c, config.ffn_ratio, config.dropout)
        self.refine = RefineHead(c, config.num_classes)

    def forward(self, feature: torch.Tensor, anchor: torch.Tensor, anchor_embed: torch.Tensor,
                temp: dict[str, torch.Tensor] | None, images: dict) -> tuple[torch.Tensor, ...]:
        if self.temporal is not None and temp is not None:
            feature = self.temporal(feature, temp["feature"], anchor_embed, temp["embed"],
                                    key_valid=temp["valid"][:, None].expand(-1, temp["feature"].shape[1]))
        feature = self.self_attn(feature, query_pos=anchor_embed)
        points = self.keypoints(anchor, feature)                                         # (B, N, P, 3)
        feature = self.deformable(feature, anchor_embed, points, images["features"], images["intrinsics"],
                                  images["cam2ego"], images["image_wh"])
        feature = self.ffn(feature)
        anchor, cls = self.refine(feature, anchor)
        return feature, anchor, cls


class DetectionDecoder(nn.Module):
    """Queries from the instance bank -> refined features and anchors, outputs of every layer."""

    def __init__(self, config: BridgeADConfig) -> None:
        super().__init__()
        self.anchor_encoder = AnchorEncoder(config.embed_dims)
        # the first layer is single-frame in Sparse4D; later layers also attend to the past
        self.layers = nn.ModuleList(DetectionLayer(config, temporal=i > 0)
                                    for i in range(config.num_det_layers))

    def forward(self, feature: torch.Tensor, anchor: torch.Tensor, temp: dict[str, torch.Tensor] | None,
                images: dict) -> tuple[torch.Tensor, torch.Tensor, list[dict[str, torch.Tensor]]]:
        if temp is not None:
            temp = dict(temp, embed=self.anchor_encoder(temp["anchor"]))
        outputs = []
        for layer in self.layers:
            feature, anchor, cls = layer(feature, anchor, self.anchor_encoder(anchor), temp, images)
            outputs.append({"anchor": anchor, "cls": cls})
        return feature, anchor, outputs
