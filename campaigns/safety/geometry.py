"""Oriented rectangles in the plane: footprints along trajectories and their overlap.

A box is (..., 5): x, y (centre, m), length (along the heading), width (m), yaw (rad).
"""

from __future__ import annotations

import numpy as np


def corners(boxes: np.ndarray) -> np.ndarray:
    """(..., 5) boxes -> (..., 4, 2) corners, counter-clockwise from front-left."""
    x, y, length, width, yaw = np.moveaxis(np.asarray(boxes, dtype=float), -1, 0)
    c, s = np.cos(yaw), np.sin(yaw)
    hl, hw = length / 2, width / 2
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)   # (4, 2) in half-extents
    dx = local[:, 0] * hl[..., None]          # (..., 4)
    dy = local[:, 1] * hw[..., None]
    cx = x[..., None] + c[..., None] * dx - s[..., None] * dy
    cy = y[..., None] + s[..., None] * dx + c[..., None] * dy
    return np.stack([cx, cy], axis=-1)


def boxes_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether boxes a (..., 5) and b (..., 5) overlap (broadcast), by the separating axis
    theorem: two convex polygons are disjoint iff some edge normal separates their
    projections. Exact for rectangles (a corner-in-box test misses crossed overlaps)."""
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    ca, cb = corners(a), corners(b)                       # (..., 4, 2)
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
