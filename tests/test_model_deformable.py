"""Deformable aggregation samples, in each camera and level, the pixel a 3D point projects to."""

import numpy as np
import torch
from model_rig import CAMERA_YAWS_DEG, cam2ego, intrinsics

from bridgead.model.deformable import BoxKeypoints, aggregate
from bridgead.model.geometry import project_points

W, H = 64, 32
STRIDES = (1, 2, 4)
CAMS = len(CAMERA_YAWS_DEG)


def pattern_features(channels: int = 2) -> list[torch.Tensor]:
    """Per level (1, Cam, C, H/s, W/s): channel 0 = 1000 cam + 100 level + column, channel 1 = row."""
    feats = []
    for level, s in enumerate(STRIDES):
        h, w = H // s, W // s
        cols = torch.arange(w, dtype=torch.float32).expand(h, w)
        rows = torch.arange(h, dtype=torch.float32)[:, None].expand(h, w)
        per_cam = [torch.stack([1000.0 * c + 100.0 * level + cols, rows] + [rows] * (channels - 2))
                   for c in range(CAMS)]
        feats.append(torch.stack(per_cam)[None])
    return feats


def rig() -> tuple[torch.Tensor, torch.Tensor]:
    k = torch.as_tensor(intrinsics(W, H), dtype=torch.float32).expand(1, CAMS, 3, 3).clone()
    c2e = torch.stack([torch.as_tensor(cam2ego(y), dtype=torch.float32) for y in CAMERA_YAWS_DEG])[None]
    return k, c2e


def point_for_pixel(cam: int, u: float, v: float, depth: float) -> torch.Tensor:
    """Ego-frame point that camera `cam` sees at pixel (u, v) at `depth` metres."""
    k = intrinsics(W, H)
    ray = np.linalg.inv(k) @ np.array([u, v, 1.0]) * depth
    pose = cam2ego(CAMERA_YAWS_DEG[cam])
    return torch.as_tensor(pose[:3, :3] @ ray + pose[:3, 3], dtype=torch.float32)


def one_hot_weights(n: int, p: int, cam: int, level: int, groups: int = 2) -> torch.Tensor:
    w = torch.zeros(1, n, p, CAMS, len(STRIDES), groups)
    w[:, :, 0, cam, level] = 1.0
    return w


def test_samples_projected_pixel_in_every_camera_and_level():
    k, c2e = rig()
    feats = pattern_features()
    for cam in (0, 1, 3, 5):
        for level, s in enumerate(STRIDES):
            # a feature-pixel centre (j, i) at stride s lies at image pixel (j + 0.5) s - 0.5
            j, i = (W // s) // 3, (H // s) // 2
            u, v = (j + 0.5) * s - 0.5, (i + 0.5) * s - 0.5
            pts = point_for_pixel(cam, u, v, depth=12.0).view(1, 1, 1, 3)
            out = aggregate(feats, pts, one_hot_weights(1, 1, cam, level), k, c2e, (W, H))
            expected = torch.tensor([1000.0 * cam + 100 * level + j, float(i)])
            assert torch.allclose(out[0, 0], expected, atol=1e-3)


def test_bilinear_between_pixels_and_zero_outside_or_behind():
    k, c2e = rig()
    feats = pattern_features()
    pts = point_for_pixel(0, 10.5, 7.25, depth=8.0).view(1, 1, 1, 3)          # stride-1 level
    out = aggregate(feats, pts, one_hot_weights(1, 1, 0, 0), k, c2e, (W, H))
    assert torch.allclose(out[0, 0], torch.tensor([10.5, 7.25]), atol=1e-3)
    # A point behind CAM_FRONT (in front of CAM_BACK) gets no weight from CAM_FRONT.
    behind = torch.tensor([[[[-10.0, 0.0, 1.6]]]])
    uv, front = project_points(behind[:, :, 0], k, c2e)
    assert not bool(front[0, 0, 0]) and bool(front[0, 3, 0])
    assert torch.all(aggregate(feats, behind, one_hot_weights(1, 1, 0, 0), k, c2e, (W, H)) == 0)
    back = aggregate(feats, behind, one_hot_weights(1, 1, 3, 0), k, c2e, (W, H))
    assert back[0, 0, 0] >= 3000                                                   # CAM_BACK's pattern
    # Off the image: zeros (grid_sample padding).
    off = point_for_pixel(0, -40.0, 5.0, depth=8.0).view(1, 1, 1, 3)
    assert torch.all(aggregate(feats, off, one_hot_weights(1, 1, 0, 0), k, c2e, (W, H)) == 0)


def test_weights_mix_points_and_groups_linearly():
    k, c2e = rig()
    feats = pattern_features()
    pts = torch.stack([point_for_pixel(0, 3.0, 4.0, 10.0), point_for_pixel(0, 20.0, 9.0, 10.0)])
    pts = pts.view(1, 1, 2, 3)
    w = torch.zeros(1, 1, 2, CAMS, len(STRIDES), 2)
    w[0, 0, 0, 0, 0] = torch.tensor([0.25, 1.0])     # group 0 (channel 0), group 1 (channel 1)
    w[0, 0, 1, 0, 0] = torch.tensor([0.75, 0.0])
    out = aggregate(feats, pts, w, k, c2e, (W, H))
    assert torch.allclose(out[0, 0], torch.tensor([0.25 * 3 + 0.75 * 20, 4.0]), atol=1e-3)


def test_box_keypoints_follow_size_yaw_and_centre():
    kp = BoxKeypoints(dims=8, num_learned=0)
    anchor = torch.zeros(1, 1, 11)
    anchor[..., 0:3] = torch.tensor([5.0, 2.0, 1.0])
    anchor[..., 3:6] = torch.tensor([4.0, 2.0, 1.5]).log()
    anchor[..., 6], anchor[..., 7] = 1.0, 0.0                                     # yaw 90 degrees
    pts = kp(anchor, torch.zeros(1, 1, 8))[0, 0]
    assert torch.allclose(pts[0], torch.tensor([5.0, 2.0, 1.0]))
    assert torch.allclose(pts[1], torch.tensor([5.0, 4.0, 1.0]), atol=1e-5)      # front face: +l/2 along yaw
    assert torch.allclose(pts[3], torch.tensor([4.0, 2.0, 1.0]), atol=1e-5)      # left face: +w/2
