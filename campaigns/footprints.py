"""Distances between oriented rectangles (vehicle footprints), for the per-run metrics."""

from __future__ import annotations

import numpy as np


def rectangle(cx: float, cy: float, yaw: float, length: float, width: float) -> np.ndarray:
    """Corners (4, 2) of a rectangle centred at (cx, cy), m, heading yaw, rad."""
    c, s = np.cos(yaw), np.sin(yaw)
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length / 2, width / 2]
    return half @ np.array([[c, s], [-s, c]]) + [cx, cy]


def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    # Separating axis theorem over the edge normals of both rectangles.
    for poly in (a, b):
        for i in range(2):
            edge = poly[i + 1] - poly[i]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (P,) from points (P, 2) to the segment a-b."""
    ab = b - a
    t = np.clip((p - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def rectangle_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Gap, m, between two convex quadrilaterals (4, 2); 0 when they touch or overlap."""
    if _overlap(a, b):
        return 0.0
    d = np.inf
    for p, q in ((a, b), (b, a)):
        for i in range(4):
            d = min(d, float(_point_segment(p, q[i], q[(i + 1) % 4]).min()))
    return d
