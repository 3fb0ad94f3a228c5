"""Box geometry of the metrics: oriented BEV rectangles (bridgead.planar's), yaw
differences, nuScenes' scale IoU."""

from __future__ import annotations

import math

import numpy as np

from bridgead.planar import box_corners


def bev_corners(x: float, y: float, length: float, width: float, yaw: float) -> np.ndarray:
    """(4, 2) corners of an oriented rectangle centred at (x, y), counter-clockwise."""
    return box_corners(np.array([x, y]), np.array([length, width]), np.array(yaw))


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
