"""Box encoding, frame transforms and camera projection used by the model and its users.

Anchor box layout (11 values, Sparse4D style): x, y, z (box centre, ego frame, m),
log l, log w, log h (m), sin yaw, cos yaw, vx, vy, vz (m/s, ego frame).
Ground-truth boxes (internal_apis.md): x, y, z, l, w, h, yaw, vx, vy (9 values).
Pixel convention: OpenCV, the centre of pixel (i, j) is at (u, v) = (j, i).
"""

from __future__ import annotations

import numpy as np
import torch

X, Y, Z, LOG_L, LOG_W, LOG_H, SIN_YAW, COS_YAW, VX, VY, VZ = range(11)
ANCHOR_DIMS = 11


def encode_boxes(boxes: torch.Tensor) -> torch.Tensor:
    """(..., 9) x, y, z, l, w, h, yaw, vx, vy -> (..., 11) anchor layout."""
    size = boxes[..., 3:6].clamp(min=1e-3).log()
    yaw = boxes[..., 6:7]
    vz = torch.zeros_like(yaw)
    return torch.cat([boxes[..., 0:3], size, yaw.sin(), yaw.cos(), boxes[..., 7:9], vz], dim=-1)


def decode_boxes(anchor: torch.Tensor) -> torch.Tensor:
    """(..., 11) anchor layout -> (..., 9) x, y, z, l, w, h, yaw, vx, vy."""
    size = anchor[..., LOG_L:LOG_H + 1].exp()
    yaw = torch.atan2(anchor[..., SIN_YAW], anchor[..., COS_YAW]).unsqueeze(-1)
    return torch.cat([anchor[..., 0:3], size, yaw, anchor[..., VX:VY + 1]], dim=-1)


def transform_anchors(anchor: torch.Tensor, prev_to_cur: torch.Tensor, dt: torch.Tensor) -> torch.Tensor:
    """Move anchors by their velocity for dt, then into the current ego frame.

    anchor (B, N, 11) in the previous ego frame; prev_to_cur (B, 4, 4); dt (B,) s.
    """
    rot = prev_to_cur[:, None, :3, :3]                              # (B, 1, 3, 3)
    trans = prev_to_cur[:, None, :3, 3]                              # (B, 1, 3)
    pos = anchor[..., X:Z + 1] + anchor[..., VX:VZ + 1] * dt[:, None, None]
    pos = (rot @ pos.unsqueeze(-1)).squeeze(-1) + trans
    vel = (rot @ anchor[..., VX:VZ + 1].unsqueeze(-1)).squeeze(-1)
    # yaw rotates by the heading change of the ego (rotation about z)
    dyaw = torch.atan2(prev_to_cur[:, 1, 0], prev_to_cur[:, 0, 0])[:, None]   # (B, 1)
    sin, cos = anchor[..., SIN_YAW], anchor[..., COS_YAW]
    new_sin = sin * dyaw.cos() + cos * dyaw.sin()
    new_cos = cos * dyaw.cos() - sin * dyaw.sin()
    return torch.cat([pos, anchor[..., LOG_L:LOG_H + 1], new_sin[..., None], new_cos[..., None], vel], dim=-1)


def project_points(points: torch.Tensor, intrinsics: torch.Tensor, cam2ego: torch.Tensor,
                   min_depth: float = 0.1) -> tuple[torch.Tensor, torch.Tensor]:
    """Project ego-frame points into every camera.

    points (B, N, 3); intrinsics (B, Cam, 3, 3); cam2ego (B, Cam, 4, 4).
    Returns uv (B, Cam, N, 2) pixels and in_front (B, Cam, N) bool (depth > min_depth).
    """
    ego2cam = torch.linalg.inv(cam2ego)                                      # (B, Cam, 4, 4)
    pts = torch.cat([points, torch.ones_like(points[..., :1])], dim=-1)      # (B, N, 4)
    cam = torch.einsum("bcij,bnj->bcni", ego2cam[..., :3, :], pts)           # (B, Cam, N, 3)
    pix = torch.einsum("bcij,bcnj->bcni", intrinsics, cam)                   # (B, Cam, N, 3)
    depth = pix[..., 2]
    in_front = depth > min_depth
    uv = pix[..., :2] / depth.clamp(min=min_depth).unsqueeze(-1)
    return uv, in_front


def scale_intrinsics(K: np.ndarray, src_wh: tuple[int, int], dst_wh: tuple[int, int]) -> np.ndarray:
    """K for an image resized from src (W, H) to dst (W, H), OpenCV pixel-centre convention."""
    sx = dst_wh[0] / src_wh[0]
    sy = dst_wh[1] / src_wh[1]
    out = np.asarray(K, dtype=np.float64).copy()
    out[0, 0] *= sx
    out[0, 1] *= sx
    out[1, 1] *= sy
    out[0, 2] = (out[0, 2] + 0.5) * sx - 0.5
    out[1, 2] = (out[1, 2] + 0.5) * sy - 0.5
    return out


def ego_status_vector(speed: float, yaw_rate: float, acceleration: np.ndarray) -> np.ndarray:
    """The model's ego status input (ego_status_dim 4): speed m/s, yaw rate rad/s, accel x, y m/s^2."""
    acc = np.asarray(acceleration, dtype=np.float64).reshape(-1)
    return np.array([speed, yaw_rate, acc[0], acc[1]], dtype=np.float32)


def relative_pose(ego2world_prev: torch.Tensor, ego2world_cur: torch.Tensor) -> torch.Tensor:
    """(B, 4, 4) transform taking previous-ego-frame points into the current ego frame."""
    return torch.linalg.inv(ego2world_cur) @ ego2world_prev
