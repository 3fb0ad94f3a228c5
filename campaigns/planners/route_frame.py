"""Route-relative coordinates on a polyline: what a planner can do with Observation.route.

RouteFrame(points (P, 2)) gives arc length s (m, 0 at the first point), lateral offset l
(m, left positive), positions and headings (per segment, or continuous: smooth_heading),
vectorised over numpy arrays.
"""

from __future__ import annotations

import numpy as np

from campaigns.planners.numeric import clip


class RouteFrame:
    def __init__(self, points: np.ndarray):
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
            raise ValueError(f"route polyline must be (P>=2, 2), got {pts.shape}")
        seg = np.diff(pts, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        keep = np.concatenate([[True], lengths > 1e-6])   # drop repeated points
        pts = pts[keep]
        if pts.shape[0] < 2:
            raise ValueError("route polyline has fewer than two distinct points")
        self.points = pts                                   # (P, 2)
        seg = np.diff(pts, axis=0)                           # (P-1, 2)
        self._len = np.linalg.norm(seg, axis=1)              # (P-1,)
        self._dir = seg / self._len[:, None]                 # (P-1, 2) unit
        self.s = np.concatenate([[0.0], np.cumsum(self._len)])   # (P,)
        self.length = float(self.s[-1])

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(s, l) of world points xy (..., 2); beyond the ends s extends along the end tangents."""
        q = np.asarray(xy, dtype=float)
        flat = q.reshape(-1, 2)                              # (Q, 2)
        rel = flat[:, None, :] - self.points[None, :-1, :]   # (Q, P-1, 2)
        along = np.einsum("qpk,pk->qp", rel, self._dir)      # (Q, P-1)
        t = clip(along, 0.0, self._len[None, :])
        closest = self.points[None, :-1, :] + t[..., None] * self._dir[None]
        d2 = np.sum((flat[:, None, :] - closest) ** 2, axis=-1)
        i = np.argmin(d2, axis=1)                            # (Q,)
        a = along[np.arange(len(i)), i]
        last = len(self._len) - 1
        # Clamp inside interior segments; let the first and last extend.
        a = np.where((i == 0) & (a < 0), a, np.where((i == last) & (a > self._len[i]), a,
                                                     clip(a, 0.0, self._len[i])))
        d = self._dir[i]
        r = rel[np.arange(len(i)), i]
        lat = d[:, 0] * r[:, 1] - d[:, 1] * r[:, 0]
        s = self.s[i] + a
        return s.reshape(q.shape[:-1]), lat.reshape(q.shape[:-1])

    def _locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        i = clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self._len) - 1)
        return i, s - self.s[i]

    def heading(self, s: np.ndarray | float) -> np.ndarray:
        i, _ = self._locate(np.asarray(s, dtype=float))
        d = self._dir[i]
        return np.arctan2(d[..., 1], d[..., 0])

    def smooth_heading(self, s: np.ndarray | float) -> np.ndarray:
        """Heading (rad) interpolated between segment midpoints: continuous in s, unlike
        heading(), whose per-segment steps tilt a tangent by up to one vertex's turn."""
        mid = 0.5 * (self.s[:-1] + self.s[1:])
        seg = np.unwrap(np.arctan2(self._dir[:, 1], self._dir[:, 0]))
        return np.interp(np.asarray(s, dtype=float), mid, seg)

    def position(self, s: np.ndarray | float, l: np.ndarray | float = 0.0) -> np.ndarray:
        """World points (..., 2) of (s, l); headings are per segment, smoothed at the
        vertices by blending the two neighbouring segment normals."""
        s = np.asarray(s, dtype=float)
        l = np.broadcast_to(np.asarray(l, dtype=float), s.shape)
        i, ds = self._locate(s)
        d = self._dir[i]                                     # (..., 2)
        base = self.points[i] + ds[..., None] * d
        # Normal blended towards the next/previous segment near vertices, so that offset
        # paths do not kink at polyline corners.
        frac = clip(ds / self._len[i], 0.0, 1.0)
        nxt = self._dir[np.minimum(i + 1, len(self._len) - 1)]
        prv = self._dir[np.maximum(i - 1, 0)]
        w_next = clip(frac - 0.5, 0.0, 0.5)[..., None]
        w_prev = clip(0.5 - frac, 0.0, 0.5)[..., None]
        blend = d + w_next * (nxt - d) + w_prev * (prv - d)
        blend = blend / np.linalg.norm(blend, axis=-1, keepdims=True)
        normal = np.stack([-blend[..., 1], blend[..., 0]], axis=-1)
        return base + l[..., None] * normal
