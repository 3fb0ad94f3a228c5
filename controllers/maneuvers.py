"""The tracking maneuvers, as timed trajectories in the frame of the car's start pose.

Every maneuver starts at the origin heading along +x at its speed V, with a straight
lead-in and a straight run-out. Geometry (issue 3):
- double_lane_change: lateral offset rising as a quintic from 0 to 3.5 m over 30 m,
  held for 25 m, back to 0 over 25 m, at constant speed V;
- slalom: sine lateral offset, amplitude 1.5 m, wavelength 36 m, five periods; the
  amplitude is blended in and out over the first and last half period (quintic) so the
  path has no heading kink where it leaves the lead-in;
- stop_and_go: straight, speed V -> 0 -> V -> 0 with 2 m/s^2 ramps and 3 s holds;
- curve: a left arc of constant radius 60 m through 90 degrees;
- hard_stop: straight, speed V then down to 0 at 6 m/s^2, held stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MANEUVER_NAMES: tuple[str, ...] = ("double_lane_change", "slalom", "stop_and_go", "curve", "hard_stop")
SAMPLE_DT = 0.02      # s, spacing of the trajectory samples
LEAD_IN_M = 20.0
RUN_OUT_M = 30.0


@dataclass(frozen=True)
class TimedTrajectory:
    """t (N,) s from 0, xy (N, 2) m, v (N,) m/s; yaw0 is the start heading."""

    name: str
    t: np.ndarray
    xy: np.ndarray
    v: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def yaw0(self) -> float:
        """Heading of the first segment of non-zero length (0 if the trajectory never moves)."""
        d = np.diff(self.xy, axis=0)
        moving = np.hypot(d[:, 0], d[:, 1]) > 1e-6
        if not np.any(moving):
            return 0.0
        first = d[int(np.argmax(moving))]
        return math.atan2(first[1], first[0])

    def transformed(self, x0: float, y0: float, yaw0: float, t0: float = 0.0) -> TimedTrajectory:
        """The same trajectory started at world pose (x0, y0, yaw0) and time t0."""
        c, s = math.cos(yaw0), math.sin(yaw0)
        rot = np.array([[c, -s], [s, c]])
        return TimedTrajectory(self.name, self.t + t0, self.xy @ rot.T + np.array([x0, y0]), self.v)


def _quintic(u: np.ndarray) -> np.ndarray:
    """Smooth step 0 -> 1 on u in [0, 1] with zero slope and curvature at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u ** 3 * (10 - 15 * u + 6 * u * u)


def _path_by_offset(length: float, offset) -> tuple[np.ndarray, np.ndarray]:
    """Path (M, 2) and its arc length (M,) of y = offset(x), x in [0, length]."""
    x = np.arange(0.0, length + 1e-9, 0.05)
    xy = np.stack([x, offset(x)], axis=1)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    return xy, s


def _timed(name: str, path_xy: np.ndarray, path_s: np.ndarray, t: np.ndarray, v: np.ndarray
           ) -> TimedTrajectory:
    """Place a speed profile v(t) on a path: s(t) = integral of v, xy = path(s)."""
    s_t = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    s_t = np.minimum(s_t, path_s[-1])
    xy = np.stack([np.interp(s_t, path_s, path_xy[:, 0]), np.interp(s_t, path_s, path_xy[:, 1])], axis=1)
    return TimedTrajectory(name, t, xy, v)


def _constant_speed(name: str, path_xy: np.ndarray, path_s: np.ndarray, speed: float) -> TimedTrajectory:
    t = np.arange(0.0, path_s[-1] / speed + 1e-9, SAMPLE_DT)
    return _timed(name, path_xy, path_s, t, np.full(t.shape, speed))


def _speed_profile(segments: list[tuple[float, float]], v0: float) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise-linear speed profile from (duration s, end speed) segments."""
    times, speeds = [0.0], [v0]
    for duration, v_end in segments:
        times.append(times[-1] + duration)
        speeds.append(v_end)
    t = np.arange(0.0, times[-1] + 1e-9, SAMPLE_DT)
    return t, np.interp(t, times, speeds)


def build_maneuver(name: str, speed: float) -> TimedTrajectory:
    """The maneuver `name` at speed `speed` (m/s, > 0), in the start-pose frame."""
    if name not in MANEUVER_NAMES:
        raise ValueError(f"unknown maneuver {name!r}; known: {', '.join(MANEUVER_NAMES)}")
    if not (math.isfinite(speed) and 0.5 <= speed <= 40.0):
        raise ValueError(f"maneuver speed {speed} m/s outside [0.5, 40]")
    if name == "double_lane_change":
        a, b, c = LEAD_IN_M, LEAD_IN_M + 30.0, LEAD_IN_M + 55.0

        def offset(x):
            return 3.5 * (_quintic((x - a) / 30.0) - _quintic((x - c) / 25.0))
        xy, s = _path_by_offset(c + 25.0 + RUN_OUT_M, offset)
        del b
        return _constant_speed(name, xy, s, speed)
    if name == "slalom":
        wavelength, periods, amp = 36.0, 5, 1.5
        start, end = LEAD_IN_M, LEAD_IN_M + periods * wavelength
        half = wavelength / 2

        def offset(x):
            envelope = _quintic((x - start) / half) * (1 - _quintic((x - end + half) / half))
            return amp * envelope * np.sin(2 * math.pi * (x - start) / wavelength)
        xy, s = _path_by_offset(end + RUN_OUT_M, offset)
        return _constant_speed(name, xy, s, speed)
    if name == "curve":
        radius = 60.0
        arc = np.arange(0.0, radius * math.pi / 2 + 1e-9, 0.05)
        lead = np.arange(0.0, LEAD_IN_M, 0.05)
        ang = arc / radius
        arc_xy = np.stack([LEAD_IN_M + radius * np.sin(ang), radius * (1 - np.cos(ang))], axis=1)
        out = np.arange(0.05, 20.0 + 1e-9, 0.05)
        out_xy = arc_xy[-1] + np.stack([np.zeros_like(out), out], axis=1)   # heading +y after 90 deg
        xy = np.concatenate([np.stack([lead, np.zeros_like(lead)], axis=1), arc_xy, out_xy])
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        return _constant_speed(name, xy, s, speed)
    if name == "stop_and_go":
        ramp = speed / 2.0
        t, v = _speed_profile([(3.0, speed), (ramp, 0.0), (3.0, 0.0), (ramp, speed), (3.0, speed),
                               (ramp, 0.0), (3.0, 0.0)], speed)
    else:  # hard_stop
        t, v = _speed_profile([(2.0, speed), (speed / 6.0, 0.0), (2.0, 0.0)], speed)
    length = float(np.sum(v) * SAMPLE_DT) + 10.0
    xy, s = _path_by_offset(length, lambda x: np.zeros_like(x))
    return _timed(name, xy, s, t, v)


# Where each maneuver starts on the `straight` world (ground x -100..340, y -48..52): far
# enough back for the longest run, and low enough for the left-hand curve to stay on it.
STRAIGHT_WORLD_ORIGIN = (-90.0, 0.0, 0.0)
CURVE_ORIGIN = (-90.0, -44.0, 0.0)


def maneuver_origin(name: str) -> tuple[float, float, float]:
    """World start pose (x, y, yaw) of maneuver `name` on the `straight` world."""
    return CURVE_ORIGIN if name == "curve" else STRAIGHT_WORLD_ORIGIN


def load_reference_csv(path: str) -> TimedTrajectory:
    """A trajectory from a CSV with a header and columns t,x,y,v (world frame)."""
    import csv

    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = {"t", "x", "y", "v"} - set(reader.fieldnames or [])
        if missing:
            raise ValueError(f"{path}: missing column(s) {sorted(missing)}; need t,x,y,v")
        rows = [(float(r["t"]), float(r["x"]), float(r["y"]), float(r["v"])) for r in reader]
    if len(rows) < 2:
        raise ValueError(f"{path}: need at least 2 rows, got {len(rows)}")
    arr = np.asarray(rows)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{path}: non-finite values")
    if np.any(np.diff(arr[:, 0]) <= 0):
        raise ValueError(f"{path}: times not strictly increasing")
    if np.any(arr[:, 3] < 0):
        raise ValueError(f"{path}: negative speed")
    return TimedTrajectory("reference_csv", arr[:, 0], arr[:, 1:3], arr[:, 3])
