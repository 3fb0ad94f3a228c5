"""Box geometry shared by the metrics: oriented BEV rectangles, overlap tests, yaw differences."""

from __future__ import annotations

import math

import numpy as np


def bev_corners(x: float, y: float, length: float, width: float, yaw: float) -> np.ndarray:
    """(4, 2) corners of an oriented rectangle centred at (x, y), counter-clockwise."""
    c, s = math.cos(yaw), math.sin(yaw)
    hl, hw = length / 2.0, width / 2.0
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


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
