"""Route-relative road geometry, in the style of highway-env's lanes (own code).

A `Path` is a chain of segments (straight lines and circular arcs) with an arc-length
coordinate s (m) and a signed lateral offset l (m, left positive). Paths serve as the
world's reference line, as ego routes and as the centre lines of roads. Beyond both ends a
path extends along its end tangents, so every s maps to a point.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from controllers.interface import wrap_angle


@dataclass(frozen=True)
class StraightSegment:
    """A straight piece: start (x, y) in m, heading in rad, length in m."""

    start: tuple[float, float]
    heading: float
    length: float

    def position(self, s: float, l: float) -> np.ndarray:
        """World (x, y), m, of the point at arc length s (m, from this segment's start) and offset l."""
        c, si = math.cos(self.heading), math.sin(self.heading)
        return np.array([self.start[0] + s * c - l * si, self.start[1] + s * si + l * c])

    def heading_at(self, s: float) -> float:
        """Heading, rad, at arc length s, m."""
        return self.heading

    def local_coordinates(self, xy: np.ndarray) -> tuple[float, float]:
        """(s, l), m, of a world point relative to this segment (s may fall outside [0, length])."""
        dx, dy = float(xy[0]) - self.start[0], float(xy[1]) - self.start[1]
        c, si = math.cos(self.heading), math.sin(self.heading)
        return dx * c + dy * si, -dx * si + dy * c

    def offset(self, l: float) -> StraightSegment:
        """The parallel segment l m to the left."""
        p = self.position(0.0, l)
        return StraightSegment((float(p[0]), float(p[1])), self.heading, self.length)

    @property
    def end(self) -> np.ndarray:
        return self.position(self.length, 0.0)


@dataclass(frozen=True)
class ArcSegment:
    """A circular arc: centre (x, y) m, radius m, start angle rad (of the radius vector), and
    turn +1 (counter-clockwise, a left bend) or -1 (clockwise, a right bend); length m."""

    center: tuple[float, float]
    radius: float
    start_angle: float
    turn: int
    length: float

    def _phi(self, s: float) -> float:
        return self.start_angle + self.turn * s / self.radius

    def position(self, s: float, l: float) -> np.ndarray:
        """World (x, y), m, at arc length s (m, from this segment's start) and offset l (left +)."""
        r = self.radius - self.turn * l  # left of travel is towards the centre on a left bend
        phi = self._phi(s)
        return np.array([self.center[0] + r * math.cos(phi), self.center[1] + r * math.sin(phi)])

    def heading_at(self, s: float) -> float:
        """Heading, rad, at arc length s, m."""
        return wrap_angle(self._phi(s) + self.turn * math.pi / 2.0)

    def local_coordinates(self, xy: np.ndarray) -> tuple[float, float]:
        """(s, l), m, of a world point; s is measured along this arc (may fall outside [0, length])."""
        dx, dy = float(xy[0]) - self.center[0], float(xy[1]) - self.center[1]
        r = math.hypot(dx, dy)
        dphi = wrap_angle(math.atan2(dy, dx) - self.start_angle) * self.turn
        # Put the angle where it is nearest to the arc's span (matters for long arcs).
        span = self.length / self.radius
        if dphi < -0.5 * (2 * math.pi - span):
            dphi += 2 * math.pi
        s = dphi * self.radius
        l = (self.radius - r) * self.turn
        return s, l

    def offset(self, l: float) -> ArcSegment:
        """The parallel arc l m to the left (same angular span)."""
        r = self.radius - self.turn * l
        if r <= 0.0:
            raise ValueError(f"offset {l} m collapses an arc of radius {self.radius} m")
        return ArcSegment(self.center, r, self.start_angle, self.turn, self.length * r / self.radius)

    @property
    def end(self) -> np.ndarray:
        return self.position(self.length, 0.0)


Segment = StraightSegment | ArcSegment


class Path:
    """A chain of segments with arc length s, m, starting at `s_start` (may be negative).

    position(s, l) -> (2,) world xy, m; heading_at(s) -> rad; local_coordinates(xy) ->
    (s, l), m; polyline(ds) -> (P, 2). Outside [s_start, s_end] the path continues along
    the tangent of its first / last segment.
    """

    def __init__(self, segments: list[Segment], s_start: float = 0.0):
        if not segments:
            raise ValueError("a path needs at least one segment")
        self.segments = list(segments)
        self.s_start = float(s_start)
        self._starts = np.cumsum([0.0] + [seg.length for seg in segments])[:-1] + self.s_start
        self._starts_list: list[float] = self._starts.tolist()  # for scalar look-ups (bisect)
        self.length = float(sum(seg.length for seg in segments))
        self.s_end = self.s_start + self.length

    # --- construction helpers -------------------------------------------------------
    @staticmethod
    def build(start: tuple[float, float], heading: float, pieces: list[tuple], s_start: float = 0.0) -> Path:
        """Chain pieces ("straight", length_m) and ("arc", radius_m, angle_rad signed, left +)
        from a start point (m) and heading (rad)."""
        segs: list[Segment] = []
        pos = np.asarray(start, dtype=float)
        hdg = float(heading)
        for piece in pieces:
            if piece[0] == "straight":
                seg: Segment = StraightSegment((float(pos[0]), float(pos[1])), hdg, float(piece[1]))
            elif piece[0] == "arc":
                radius, angle = float(piece[1]), float(piece[2])
                turn = 1 if angle > 0 else -1
                normal = hdg + turn * math.pi / 2.0  # direction from the start point to the centre
                center = (float(pos[0] + radius * math.cos(normal)),
                          float(pos[1] + radius * math.sin(normal)))
                seg = ArcSegment(center, radius, wrap_angle(normal + math.pi), turn, radius * abs(angle))
            else:
                raise ValueError(f"unknown path piece {piece[0]!r}")
            segs.append(seg)
            pos = seg.end
            hdg = seg.heading_at(seg.length)
        return Path(segs, s_start)

    def offset(self, l: float) -> Path:
        """The parallel path l m to the left. Its s runs proportionally on arcs, so only
        straight paths keep s aligned with this one."""
        return Path([seg.offset(l) for seg in self.segments], self.s_start)

    # --- queries --------------------------------------------------------------------
    def _locate(self, s: float) -> tuple[Segment, float]:
        # bisect_right on the same values = np.searchsorted(side="right") (NaN included: past the end).
        i = bisect.bisect_right(self._starts_list, s) - 1
        i = min(max(i, 0), len(self.segments) - 1)
        return self.segments[i], s - self._starts_list[i]

    def position(self, s: float, l: float = 0.0) -> np.ndarray:
        """World (x, y), m, of route coordinates (s, l), m."""
        s = float(s)
        if s < self.s_start:
            seg = self.segments[0]
            base = seg.position(0.0, l)
            h = seg.heading_at(0.0)
            d = s - self.s_start
            return base + d * np.array([math.cos(h), math.sin(h)])
        if s > self.s_end:
            seg = self.segments[-1]
            base = seg.position(seg.length, l)
            h = seg.heading_at(seg.length)
            d = s - self.s_end
            return base + d * np.array([math.cos(h), math.sin(h)])
        seg, ds = self._locate(s)
        return seg.position(ds, l)

    def positions(self, s: np.ndarray, l: np.ndarray) -> np.ndarray:
        """Vectorised position: (N, 2) world xy, m, for arrays s (N,) and l (N,), m."""
        s = np.asarray(s, dtype=float)
        l = np.broadcast_to(np.asarray(l, dtype=float), s.shape)
        out = np.empty(s.shape + (2,))
        idx = np.clip(np.searchsorted(self._starts, s, side="right") - 1, 0, len(self.segments) - 1)
        for i, seg in enumerate(self.segments):
            m = idx == i
            if not m.any():
                continue
            ds = s[m] - float(self._starts[i])
            if isinstance(seg, StraightSegment):
                c, si = math.cos(seg.heading), math.sin(seg.heading)
                out[m, 0] = seg.start[0] + ds * c - l[m] * si
                out[m, 1] = seg.start[1] + ds * si + l[m] * c
            else:
                r = seg.radius - seg.turn * l[m]
                phi = seg.start_angle + seg.turn * ds / seg.radius
                out[m, 0] = seg.center[0] + r * np.cos(phi)
                out[m, 1] = seg.center[1] + r * np.sin(phi)
        # Beyond the ends: along the end tangents (arcs do not extend as arcs).
        for mask, s_ref in ((s < self.s_start, self.s_start), (s > self.s_end, self.s_end)):
            if mask.any() and not (s_ref == self.s_start and isinstance(self.segments[0], StraightSegment)) \
                    and not (s_ref == self.s_end and isinstance(self.segments[-1], StraightSegment)):
                out[mask] = np.array([self.position(a, b) for a, b in zip(s[mask], l[mask], strict=True)])
        return out

    def heading_at(self, s: float) -> float:
        """Heading of the path, rad, at arc length s, m."""
        seg, ds = self._locate(min(max(float(s), self.s_start), self.s_end))
        return seg.heading_at(min(max(ds, 0.0), seg.length))

    def local_coordinates(self, xy) -> tuple[float, float]:
        """(s, l), m, of a world point (x, y), m: the nearest segment wins; beyond the ends
        s extends along the end tangents."""
        xy = np.asarray(xy, dtype=float)
        best: tuple[float, float, float] | None = None  # (distance, s, l)
        n = len(self.segments)
        for i, seg in enumerate(self.segments):
            s_loc, l_loc = seg.local_coordinates(xy)
            lo = -math.inf if i == 0 else 0.0
            hi = math.inf if i == n - 1 else seg.length
            if isinstance(seg, ArcSegment):
                lo, hi = max(lo, -seg.radius), min(hi, seg.length + seg.radius)
            s_c = min(max(s_loc, lo), hi)
            if s_c == s_loc:
                dist = abs(l_loc)
            else:
                dist = float(np.linalg.norm(seg.position(min(max(s_c, 0.0), seg.length), 0.0) - xy))
            if best is None or dist < best[0] - 1e-9:
                best = (dist, s_loc + float(self._starts[i]), l_loc)
        assert best is not None
        return best[1], best[2]

    def polyline(self, ds: float = 1.0, l: float = 0.0, s0: float | None = None,
                 s1: float | None = None) -> np.ndarray:
        """(P, 2) world points, m, every ~ds m from s0 to s1 (default: the whole path) at offset l."""
        s0 = self.s_start if s0 is None else float(s0)
        s1 = self.s_end if s1 is None else float(s1)
        n = max(2, int(math.ceil(abs(s1 - s0) / ds)) + 1)
        ss = np.linspace(s0, s1, n)
        return self.positions(ss, np.full(n, float(l)))
