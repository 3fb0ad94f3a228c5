"""A Reference turned into a dense timed path the trackers can sample and project onto.

The planner's plan is 7 points 0.5 s apart (the current pose prepended). Linear
interpolation of those would put corners into the path, so x(t) and y(t) are
interpolated with the modified Akima spline (no overshoot on flat stretches, which a
stopping plan is), then sampled densely once per new reference; every tracker step is
then only `np.interp`.

Past its last point the path is extended along its final heading at its final speed,
or held in place when the plan ends stopped (final speed below `STOP_SPEED_MPS`).
Before its first point it is held at the first point.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import Akima1DInterpolator

from controllers.interface import Reference

STOP_SPEED_MPS = 0.3       # below this a plan's end is a stop, its heading is carried forward
DENSE_STEP_S = 0.02        # sampling step of the dense path
EXTEND_S = 6.0             # how far past the last point the dense path reaches


class TimedPath:
    """Dense samples of a reference: t (M,), xy (M, 2), yaw (M,) unwrapped, v (M,), a (M,),
    s (M,) arc length, kappa (M,) curvature, all on a uniform time grid."""

    def __init__(self, reference: Reference, fallback_yaw: float = 0.0, validate: bool = True,
                 dense_step_s: float = DENSE_STEP_S, extend_s: float = EXTEND_S) -> None:
        if validate:
            reference.validate()
        t_knots = np.asarray(reference.t, dtype=float)      # (N,)
        xy_knots = np.asarray(reference.xy, dtype=float)    # (N, 2)
        self.t_start = float(t_knots[0])
        self.t_end = float(t_knots[-1])
        self.step = float(dense_step_s)
        # one uniform grid for the plan and its extension, so sampling is a single lerp
        n_in = int(math.floor((self.t_end - self.t_start) / dense_step_s + 1e-9)) + 1
        n_total = n_in + int(math.ceil(extend_s / dense_step_s))
        t_all = self.t_start + dense_step_s * np.arange(n_total)
        inside = t_all <= self.t_end + 1e-12
        t_in = t_all[inside]
        if t_in[-1] < self.t_end - 1e-12:
            t_in = np.append(t_in, self.t_end)
        t_in = np.clip(t_in, self.t_start, self.t_end)      # rounding must not step outside the knots
        spline = Akima1DInterpolator(t_knots, xy_knots, method="makima", extrapolate=True)
        xy_in = spline(t_in)                                 # (n_in', 2)
        dxy_in = spline(t_in, 1)                             # (n_in', 2) m/s
        speed_in = np.hypot(dxy_in[:, 0], dxy_in[:, 1])
        if reference.v is not None:
            v_in = np.interp(t_in, t_knots, np.asarray(reference.v, dtype=float))
        else:
            v_in = speed_in
        v_in = np.maximum(v_in, 0.0)

        # Heading from the path's direction of travel; where the path stands still the
        # last valid heading is carried (forward, then backward for a leading stop).
        m_in = len(t_in)
        yaw_in = np.full(m_in, np.nan)
        moving = speed_in > STOP_SPEED_MPS
        yaw_in[moving] = np.arctan2(dxy_in[moving, 1], dxy_in[moving, 0])
        if not np.any(moving):
            yaw_in[:] = fallback_yaw
        else:
            idx = np.where(moving, np.arange(m_in), -1)
            idx = np.maximum.accumulate(idx)
            first = int(np.argmax(moving))
            idx[idx < 0] = first
            yaw_in = yaw_in[idx]
        yaw_in = np.unwrap(yaw_in)
        # keep the path's heading within pi of the car's so heading errors are small angles
        yaw_in += 2 * math.pi * round((fallback_yaw - yaw_in[0]) / (2 * math.pi))

        # Extension past the end (grid points after t_end), from the state at t_end.
        t_ext = t_all[~inside]
        v_end = float(v_in[-1])
        yaw_end = float(yaw_in[-1])
        if v_end > STOP_SPEED_MPS:
            ds = v_end * (t_ext - self.t_end)
            xy_ext = xy_in[-1] + ds[:, None] * np.array([math.cos(yaw_end), math.sin(yaw_end)])
            v_ext = np.full(len(t_ext), v_end)
        else:
            xy_ext = np.repeat(xy_in[-1:], len(t_ext), axis=0)
            v_ext = np.zeros(len(t_ext))
        if len(t_in) > int(np.count_nonzero(inside)):
            # t_end itself was appended to evaluate the end state; resample the plan on the grid
            grid_in = t_all[inside]
            xy_in = np.stack([np.interp(grid_in, t_in, xy_in[:, 0]), np.interp(grid_in, t_in, xy_in[:, 1])],
                             axis=1)
            yaw_in = np.interp(grid_in, t_in, yaw_in)
            v_in = np.interp(grid_in, t_in, v_in)
        self.t = t_all
        self.xy = np.concatenate([xy_in, xy_ext])
        self.yaw = np.concatenate([yaw_in, np.full(len(t_ext), yaw_end)])
        self.v = np.concatenate([v_in, v_ext])
        self.a = np.gradient(self.v, self.t)
        seg = np.hypot(*np.diff(self.xy, axis=0).T)
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        dyaw = np.gradient(self.yaw)
        ds_c = np.gradient(self.s)
        self.kappa = np.where(ds_c > 1e-6, dyaw / np.maximum(ds_c, 1e-6), 0.0)
        # (M, 5) table for sampling: x, y, yaw, v, kappa
        self._table = np.stack([self.xy[:, 0], self.xy[:, 1], self.yaw, self.v, self.kappa], axis=1)

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """xy (K, 2), yaw (K,), v (K,), kappa (K,) at absolute `times` (K,), held beyond both ends."""
        f = (np.asarray(times, dtype=float) - self.t_start) * (1.0 / self.step)
        f = np.minimum(np.maximum(f, 0.0), len(self.t) - 1.0)
        i = np.minimum(f.astype(np.int64), len(self.t) - 2)
        w = (f - i)[:, None]
        vals = self._table[i] * (1.0 - w) + self._table[i + 1] * w      # (K, 5)
        return vals[:, 0:2], vals[:, 2], vals[:, 3], vals[:, 4]

    def acceleration(self, times: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(times, dtype=float), self.t, self.a)

    def project(self, xy: np.ndarray) -> tuple[float, float, float, int]:
        """Nearest point of the path to `xy` (2,): (arc length s, signed lateral error
        (left of the path positive), path heading there, segment index)."""
        return project_polyline(self.xy, self.yaw, self.s, xy)

    def front_axle_path(self, wheelbase: float) -> tuple[np.ndarray, np.ndarray]:
        """The path the front axle follows when the rear axle is on this one: (M, 2) xy, (M,) s."""
        key = round(wheelbase, 6)
        cached = getattr(self, "_front", None)
        if cached is None or cached[0] != key:
            fxy = self.xy + wheelbase * np.stack([np.cos(self.yaw), np.sin(self.yaw)], axis=1)
            fs = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(fxy, axis=0).T))])
            self._front = (key, fxy, fs)
        return self._front[1], self._front[2]

    def point_at_arclength(self, s: float) -> np.ndarray:
        """World xy (2,) at arc length `s` (clamped to the dense path)."""
        return np.array([np.interp(s, self.s, self.xy[:, 0]), np.interp(s, self.s, self.xy[:, 1])])

    def heading_at_arclength(self, s: float) -> float:
        return float(np.interp(s, self.s, self.yaw))


def project_polyline(poly: np.ndarray, yaw: np.ndarray, s_poly: np.ndarray, xy: np.ndarray
                     ) -> tuple[float, float, float, int]:
    """Nearest point of polyline `poly` (M, 2) with headings `yaw` (M,) and arc lengths
    `s_poly` (M,) to `xy` (2,): (s, signed lateral error, heading, segment index)."""
    p = np.asarray(xy, dtype=float)
    a = poly[:-1]
    d = poly[1:] - a                                     # (M-1, 2)
    dd = np.einsum("ij,ij->i", d, d)
    u = np.where(dd > 1e-12, np.einsum("ij,ij->i", p - a, d) / np.maximum(dd, 1e-12), 0.0)
    u = np.clip(u, 0.0, 1.0)
    foot = a + u[:, None] * d
    rel_all = p - foot
    i = int(np.argmin(np.einsum("ij,ij->i", rel_all, rel_all)))
    heading = float(yaw[i] + u[i] * (yaw[i + 1] - yaw[i]))
    rel = rel_all[i]
    lateral = -math.sin(heading) * rel[0] + math.cos(heading) * rel[1]
    s = float(s_poly[i] + u[i] * (s_poly[i + 1] - s_poly[i]))
    return s, lateral, heading, i
