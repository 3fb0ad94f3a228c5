"""Plane geometry shared by the metrics, the safety layer and data handling: oriented
boxes (corners, overlap, gaps), polylines (resampling, clipping to a box) and headings
along paths. Imports only numpy, so every package may use it (bridgead's evaluation,
campaigns).

A box given as one array is (..., 5): x, y (centre, m), length (along the heading),
width (m), yaw (rad). Corners are (..., 4, 2), counter-clockwise from front-left.
"""

from __future__ import annotations

import numpy as np

Bounds = tuple[float, float, float, float]     # x_min, y_min, x_max, y_max

_UNIT_CORNERS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])


# ---------------------------------------------------------------------- oriented boxes

def box_corners(centre: np.ndarray, size: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Corners (..., 4, 2) of rectangles: centre (..., 2), size (..., 2) length and width,
    yaw (...)."""
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]                   # (..., 1)
    half = np.asarray(size, np.float64)[..., None, :] / 2.0                  # (..., 1, 2)
    local = _UNIT_CORNERS * half                                             # (..., 4, 2)
    x = local[..., 0] * c - local[..., 1] * s
    y = local[..., 0] * s + local[..., 1] * c
    return np.stack([x, y], axis=-1) + np.asarray(centre, np.float64)[..., None, :]


def rectangle(x: float, y: float, length: float, width: float, yaw: float) -> np.ndarray:
    """Corners (4, 2) of one rectangle centred at (x, y), as box_corners. Computed as one
    (4, 2) @ (2, 2) product: the campaigns' per-run gaps were recorded with this form, and
    a BLAS product can round differently from box_corners' element-wise one."""
    c, s = np.cos(yaw), np.sin(yaw)
    half = _UNIT_CORNERS * [length / 2, width / 2]
    return half @ np.array([[c, s], [-s, c]]) + [x, y]


def corners_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two convex quadrilaterals (4, 2) overlap, by the separating axis theorem:
    two convex polygons are disjoint iff some edge normal separates their projections
    (exact for rectangles, where a corner-in-box test misses crossed overlaps)."""
    return bool(corners_overlap_many(a, b))


# Each corner's successor (np.roll(poly, -1, axis=0) as an index), for one quadrilateral
# and for two stacked ones; _PERP turns an edge (x, y) into its normal (-y, x) exactly.
_NEXT_CORNER = np.array([1, 2, 3, 0])
_NEXT_CORNER_2 = np.array([1, 2, 3, 0, 5, 6, 7, 4])
_PERP = np.array([-1.0, 1.0])


def corners_overlap_many(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """corners_overlap for many pairs at once: quadrilaterals a (..., 4, 2) and b (..., 4, 2)
    (broadcast); (...) bool, each the same answer as corners_overlap of that pair.

    The projections are one matrix-vector product per (polygon, normal), `poly @ normal`:
    numpy's stacked matmul makes the same BLAS call per item as the one-at-a-time form, so
    the values are bitwise those (an einsum or an element-wise sum rounds differently, and
    a run's recorded time to collision depends on them)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        a, b = np.broadcast_arrays(a, b)
    both = np.concatenate([a, b], axis=-2)                                    # (..., 8, 2)
    normals = (both[..., _NEXT_CORNER_2, :] - both)[..., ::-1] * _PERP        # (..., 8, 2)
    polys = both.reshape(*both.shape[:-2], 2, 1, 4, 2)                        # C-contiguous items
    proj = np.matmul(polys, normals[..., None, :, :, None])[..., 0]           # (..., 2, 8, 4)
    hi, lo = proj.max(axis=-1), proj.min(axis=-1)                             # (..., 2, 8)
    separated = (hi[..., 0, :] < lo[..., 1, :]) | (hi[..., 1, :] < lo[..., 0, :])
    return ~separated.any(axis=-1)


def boxes_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether boxes a (..., 5) and b (..., 5) overlap (broadcast): corners_overlap for
    many pairs at once, projecting on the boxes' own axes."""
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    ca = box_corners(a[..., :2], a[..., 2:4], a[..., 4])                    # (..., 4, 2)
    cb = box_corners(b[..., :2], b[..., 2:4], b[..., 4])
    axes = []
    for yaw in (a[..., 4], b[..., 4]):
        axes.append(np.stack([np.cos(yaw), np.sin(yaw)], axis=-1))
        axes.append(np.stack([-np.sin(yaw), np.cos(yaw)], axis=-1))
    separated = np.zeros(a.shape[:-1], dtype=bool)
    for axis in axes:                                     # (..., 2)
        pa = np.einsum("...kd,...d->...k", ca, axis)      # (..., 4)
        pb = np.einsum("...kd,...d->...k", cb, axis)
        separated |= (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))
    return ~separated


def _corner_edge_distances(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(..., 4, 4): distances from the corners of quadrilaterals p (..., 4, 2) (last axis)
    to the edges k -> k + 1 of q (..., 4, 2) (axis -2), by clamped projection on each edge.
    The products are matmul items as in corners_overlap_many: bitwise the values of the
    one-segment-at-a-time form (`(p - a) @ ab`, `ab @ ab`) the recorded gaps came from."""
    a = q[..., None, :]                                                       # (..., 4, 1, 2) edge starts
    ab = (q[..., _NEXT_CORNER, :] - q)[..., None, :]                          # (..., 4, 1, 2) edge vectors
    ab_col = np.swapaxes(ab, -1, -2)                                          # (..., 4, 2, 1)
    dd = np.matmul(ab, ab_col)[..., 0]                                        # (..., 4, 1) ab @ ab
    proj = np.matmul(p[..., None, :, :] - a, ab_col)[..., 0]                  # (..., 4, 4) (p - a) @ ab
    t = np.clip(proj / np.maximum(dd, 1e-12), 0.0, 1.0)
    return np.linalg.norm(p[..., None, :, :] - (a + t[..., None] * ab), axis=-1)


def corners_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Gap, m, between two convex quadrilaterals (4, 2); 0 when they touch or overlap."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if corners_overlap(a, b):
        return 0.0
    # a's corners to b's edges, then b's corners to a's edges
    per_edge = _corner_edge_distances(np.stack([a, b]), np.stack([b, a])).min(axis=-1)   # (2, 4)
    d = np.inf
    for gap in per_edge.ravel().tolist():
        d = min(d, gap)
    return d


# ---------------------------------------------------------------------- polylines

def resample_polyline(line: np.ndarray, n: int) -> np.ndarray:
    """(n, 2) points evenly spaced along the polyline (P, 2)."""
    line = np.asarray(line, np.float64)
    if len(line) == 1:
        return np.repeat(line, n, axis=0)
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return np.repeat(line[:1], n, axis=0)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, line[:, 0]), np.interp(t, s, line[:, 1])], axis=1)


def clip_polyline(line: np.ndarray, box: Bounds, step: float = 0.25) -> list[np.ndarray]:
    """Pieces of a polyline inside box (x_min, y_min, x_max, y_max), densified to `step` m."""
    length = float(np.linalg.norm(np.diff(np.asarray(line), axis=0), axis=1).sum())
    dense = resample_polyline(line, max(2, int(np.ceil(length / step)) + 1))
    x0, y0, x1, y1 = box
    inside = (dense[:, 0] >= x0) & (dense[:, 0] <= x1) & (dense[:, 1] >= y0) & (dense[:, 1] <= y1)
    pieces, start = [], None
    for i, ok in enumerate(np.append(inside, False)):
        if ok and start is None:
            start = i
        elif not ok and start is not None:
            if i - start >= 2:
                pieces.append(dense[start:i])
            start = None
    return pieces


# ---------------------------------------------------------------------- headings

def path_headings(points: np.ndarray, start_yaw: np.ndarray | float, static_dist: float) -> np.ndarray:
    """Headings (..., T) along trajectories (..., T, 2) that start at a known pose.

    Central differences inside, a backward difference at the end; a trajectory whose
    end lies within `static_dist` of its start keeps `start_yaw` throughout (the yaw of
    a standing object estimated from jitter would be noise). Following SparseDrive's
    planning post-processing (swc-17/SparseDrive, HierarchicalPlanningDecoder.rescore).
    `points[..., 0, :]` is the start position.
    """
    p = np.asarray(points, dtype=float)
    yaw = np.empty(p.shape[:-1])
    start = np.broadcast_to(np.asarray(start_yaw, dtype=float), p.shape[:-2])
    yaw[..., 0] = start
    if p.shape[-2] > 2:
        d = p[..., 2:, :] - p[..., :-2, :]
        yaw[..., 1:-1] = np.arctan2(d[..., 1], d[..., 0])
    last = p[..., -1, :] - p[..., -2, :]
    yaw[..., -1] = np.arctan2(last[..., 1], last[..., 0])
    # Where the trajectory pauses (no displacement to take a heading from), hold the last one.
    step = np.zeros(p.shape[:-1])
    if p.shape[-2] > 2:
        step[..., 1:-1] = np.linalg.norm(d, axis=-1)
    step[..., -1] = np.linalg.norm(last, axis=-1)
    for k in range(1, p.shape[-2]):
        yaw[..., k] = np.where(step[..., k] < 1e-3, yaw[..., k - 1], yaw[..., k])
    moved = np.linalg.norm(p[..., -1, :] - p[..., 0, :], axis=-1) >= static_dist
    return np.where(moved[..., None], yaw, start[..., None])
