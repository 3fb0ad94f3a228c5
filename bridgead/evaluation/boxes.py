"""Box geometry shared by the metrics: oriented BEV rectangles, overlap tests, yaw differences."""

from __future__ import annotations

import math

import numpy as np


def bev_corners(x: float, y: float, length: float, width: float, yaw: float) -> np.ndarray:
    """(4, 2) corners of an oriented rectangle centred at (x, y), counter-clockwise."""
    return corners_array(np.array([x, y]), np.array([length, width]), np.array(yaw))


def corners_array(centre: np.ndarray, size: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Many rectangles at once: centre (..., 2), size (..., 2) length and width, yaw (...)
    -> (..., 4, 2) corners, counter-clockwise (as bev_corners)."""
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]                   # (..., 1)
    half = np.asarray(size, np.float64)[..., None, :] / 2.0                  # (..., 1, 2)
    local = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]]) * half   # (..., 4, 2)
    x = local[..., 0] * c - local[..., 1] * s
    y = local[..., 0] * s + local[..., 1] * c
    return np.stack([x, y], axis=-1) + np.asarray(centre, np.float64)[..., None, :]


def rectangles_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex quadrilaterals given as (4, 2) corners."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        for n in normals:
            pa, pb = a @ n, b @ n
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def yaw_difference(a: np.ndarray | float, b: np.ndarray | float, period: float = 2 * math.pi) -> np.ndarray:
    """Smallest absolute angle between yaws, in [0, period / 2] (nuScenes' yaw_diff)."""
    diff = (np.asarray(a) - np.asarray(b) + period / 2) % period - period / 2
    return np.abs(diff)


def scale_iou(size_a: np.ndarray, size_b: np.ndarray) -> float:
    """3D IoU of two boxes after aligning centres and orientation (nuScenes' scale_iou).

    size: (l, w, h). Used for the ASE true-positive error (1 - IoU).
    """
    inter = np.prod(np.minimum(size_a, size_b))
    union = np.prod(size_a) + np.prod(size_b) - inter
    return float(inter / union) if union > 0 else 0.0
