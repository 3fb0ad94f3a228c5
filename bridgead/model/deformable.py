"""Deformable aggregation (Sparse4D style) in pure PyTorch with `grid_sample`.

Each instance has P 3D keypoints (ego frame). Every keypoint is projected into every
camera with K and cam2ego, every FPN level is sampled bilinearly at that pixel, and the
samples are summed with learned weights per camera, level, point and channel group.
Points behind a camera get weight zero; points outside an image sample zeros.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bridgead.model import geometry as geo

# Fixed keypoints in units of the box size (centre, face centres), Sparse4D's layout.
FIXED_BOX_KEYPOINTS = (
    (0.0, 0.0, 0.0), (0.5, 0.0, 0.0), (-0.5, 0.0, 0.0),
    (0.0, 0.5, 0.0), (0.0, -0.5, 0.0), (0.0, 0.0, 0.5), (0.0, 0.0, -0.5),
)


def normalized_grid(uv: torch.Tensor, image_wh: tuple[int, int]) -> torch.Tensor:
    """Pixels (OpenCV centres) -> grid_sample coordinates in [-1, 1] (align_corners=False)."""
    w, h = image_wh
    return torch.stack([(2.0 * uv[..., 0] + 1.0) / w - 1.0, (2.0 * uv[..., 1] + 1.0) / h - 1.0], dim=-1)


def aggregate(features: list[torch.Tensor], points: torch.Tensor, weights: torch.Tensor,
              intrinsics: torch.Tensor, cam2ego: torch.Tensor, image_wh: tuple[int, int]) -> torch.Tensor:
    """Weighted multi-camera, multi-level sampling of keypoints.

    features: per level (B, Cam, C, H_l, W_l); points (B, N, P, 3) ego frame;
    weights (B, N, P, Cam, L, G) with G channel groups; intrinsics (B, Cam, 3, 3) for the
    input image size image_wh (W, H); cam2ego (B, Cam, 4, 4). Returns (B, N, C).
    """
    b, n, p, _ = points.shape
    cams, c = features[0].shape[1], features[0].shape[2]
    g = weights.shape[-1]
    uv, in_front = geo.project_points(points.reshape(b, n * p, 3), intrinsics, cam2ego)   # (B, Cam, N*P, 2)
    grid = normalized_grid(uv, image_wh).reshape(b * cams, n * p, 1, 2)
    # zero weight behind the camera (those points can project to plausible pixels)
    front = in_front.reshape(b, cams, n, p).permute(0, 2, 3, 1)                             # (B, N, P, Cam)
    weights = weights * front[..., None, None].to(weights.dtype)
    out = points.new_zeros(b, n, g, c // g)
    for level, feat in enumerate(features):
        sampled = F.grid_sample(feat.flatten(0, 1), grid, mode="bilinear", padding_mode="zeros",
                                # (B*Cam, C, N*P, 1)
                                align_corners=False)
        sampled = sampled.view(b, cams, g, c // g, n, p)
        out = out + torch.einsum("bcgdnp,bnpcg->bngd", sampled, weights[..., level, :])
    return out.reshape(b, n, c)


class DeformableAggregation(nn.Module):
    """Instance feature (B, N, C) + keypoints (B, N, P, 3) -> aggregated image feature, residual, norm."""

    def __init__(self, dims: int, num_cams: int, num_levels: int, num_points: int, num_groups: int,
                 dropout: float = 0.0) -> None:
        super().__init__()
        self.shape = (num_points, num_cams, num_levels, num_groups)
        self.weights_fc = nn.Linear(dims, num_points * num_cams * num_levels * num_groups)
        self.output_proj = nn.Linear(dims, dims)
        self.drop = nn.Dropout(dropout)
        self.norm = nn.LayerNorm(dims)
        nn.init.zeros_(self.weights_fc.weight)
        nn.init.zeros_(self.weights_fc.bias)

    def forward(self, instance: torch.Tensor, anchor_embed: torch.Tensor, points: torch.Tensor,
                features: list[torch.Tensor], intrinsics: torch.Tensor, cam2ego: torch.Tensor,
                image_wh: tuple[int, int]) -> torch.Tensor:
        b, n, _ = instance.shape
        p, cams, levels, groups = self.shape
        logits = self.weights_fc(instance + anchor_embed).view(b, n, p * cams * levels, groups)
        weights = logits.softmax(dim=2).view(b, n, p, cams, levels, groups)
        agg = aggregate(features, points, weights, intrinsics, cam2ego, image_wh)
        return self.norm(instance + self.drop(self.output_proj(agg)))


class BoxKeypoints(nn.Module):
    """Keypoints of an anchor box: 7 fixed ones plus learned offsets, scaled by the box, rotated by yaw.

    anchor (B, N, 11), instance (B, N, C) -> (B, N, 7 + num_learned, 3) ego frame.
    """

    def __init__(self, dims: int, num_learned: int) -> None:
        super().__init__()
        self.register_buffer("fixed", torch.tensor(FIXED_BOX_KEYPOINTS), persistent=False)
        self.num_learned = num_learned
        self.learned_fc = nn.Linear(dims, num_learned * 3) if num_learned else None

    @property
    def num_points(self) -> int:
        return len(FIXED_BOX_KEYPOINTS) + self.num_learned

    def forward(self, anchor: torch.Tensor, instance: torch.Tensor) -> torch.Tensor:
        b, n, _ = anchor.shape
        unit = self.fixed.expand(b, n, -1, -1)                                        # (B, N, 7, 3)
        if self.learned_fc is not None:
            learned = self.learned_fc(instance).view(b, n, self.num_learned, 3).sigmoid() - 0.5
            unit = torch.cat([unit, learned], dim=2)
        size = anchor[..., geo.LOG_L:geo.LOG_H + 1].exp()[:, :, None]                  # (B, N, 1, 3)
        local = unit * size
        norm = anchor[..., geo.SIN_YAW:geo.COS_YAW + 1].norm(dim=-1).clamp(min=1e-6)
        sin = (anchor[..., geo.SIN_YAW] / norm)[:, :, None]
        cos = (anchor[..., geo.COS_YAW] / norm)[:, :, None]
        x = local[..., 0] * cos - local[..., 1] * sin
        y = local[..., 0] * sin + local[..., 1] * cos
        rotated = torch.stack([x, y, local[..., 2]], dim=-1)
        return rotated + anchor[..., None, geo.X:geo.Z + 1]
