"""Scripted actors: specs, shapes of realistic sizes, and their kinematic motion.

Actors are MuJoCo mocap bodies moved every step along route-relative timed waypoints
[t_s, s_m, l_m] on the world's reference line: interpolated in (s, l), held after the last
(and before the first) waypoint, heading along their motion (static ones at `yaw`
relative to the reference line). Each has one invisible collision box equal to its ground
truth box plus visual geoms that give each kind a distinct look.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from bridgead.interface import ACTOR_CLASSES
from worlds.errors import WorldError
from worlds.geometry import Path
from worlds.vehicle import BIT_ACTOR, BIT_EGO

ACTOR_KINDS: tuple[str, ...] = ACTOR_CLASSES

# (length, width, height), m: typical sizes (nuScenes category means are close to these).
ACTOR_SIZES: dict[str, tuple[float, float, float]] = {
    "car": (4.6, 1.9, 1.6),
    "truck": (8.0, 2.5, 3.4),
    "bus": (11.5, 2.6, 3.3),
    "motorcycle": (2.1, 0.8, 1.5),
    "cyclist": (1.8, 0.6, 1.75),
    "pedestrian": (0.6, 0.6, 1.75),
}


@dataclass
class ActorSpec:
    """A scripted actor. waypoints: [(t_s, s_m, l_m), ...] on the reference line, times
    strictly increasing; yaw: rad relative to the reference-line heading, used while the
    actor has not moved yet (static actors keep it); actor_id: stable id (None: assigned)."""

    kind: str
    waypoints: list[tuple[float, float, float]]
    yaw: float = 0.0
    target: bool = False
    actor_id: int | None = None

    def validate(self, index: int = 0) -> None:
        """Raise WorldError naming the problem in this spec (index: its position in the list)."""
        who = f"actor {index} ({self.kind!r})"
        if self.kind not in ACTOR_KINDS:
            raise WorldError(f"actor {index}: kind {self.kind!r} is not one of {ACTOR_KINDS}")
        try:
            wps = np.asarray(self.waypoints, dtype=float)
        except (TypeError, ValueError):
            raise WorldError(f"{who}: waypoints must be a list of [t_s, s_m, l_m] numbers") from None
        if wps.ndim != 2 or wps.shape[1] != 3 or len(wps) == 0:
            raise WorldError(f"{who}: waypoints must be a non-empty list of [t_s, s_m, l_m], "
                             f"got shape {wps.shape}")
        if not np.all(np.isfinite(wps)):
            raise WorldError(f"{who}: waypoints contain NaN or infinite values")
        if np.any(np.diff(wps[:, 0]) <= 0):
            i = int(np.argmax(np.diff(wps[:, 0]) <= 0)) + 1
            raise WorldError(f"{who}: waypoint times not strictly increasing at waypoint {i}")
        if not isinstance(self.yaw, numbers.Real) or not math.isfinite(self.yaw):
            raise WorldError(f"{who}: yaw must be a finite number (rad), got {self.yaw!r}")
        bad_id = not isinstance(self.actor_id, (int, np.integer)) or self.actor_id < 0
        if self.actor_id is not None and bad_id:
            raise WorldError(f"{who}: actor_id must be a non-negative int, got {self.actor_id!r}")


class ActorTrack:
    """The scripted motion of one actor on a reference line. Positions m, times s, rad."""

    def __init__(self, spec: ActorSpec, reference: Path, size: tuple[float, float, float] | None = None):
        """size: (length, width, height), m (None: the class's ACTOR_SIZES)."""
        self.spec = spec
        self.ref = reference
        wps = np.asarray(spec.waypoints, dtype=float)
        self.t, self.s, self.l = wps[:, 0], wps[:, 1], wps[:, 2]
        self.size = ACTOR_SIZES[spec.kind] if size is None else tuple(float(v) for v in size)
        pts = np.array([reference.position(s, l) for s, l in zip(self.s, self.l, strict=True)])
        # Heading of each interval's motion (None where the actor stands still).
        self._seg_heading: list[float | None] = []
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            d = b - a
            self._seg_heading.append(math.atan2(d[1], d[0]) if np.hypot(*d) > 1e-3 else None)
        s0 = float(self.s[0])
        self.static_yaw = reference.heading_at(s0) + float(spec.yaw)

    def pose_table(self, times: np.ndarray) -> np.ndarray:
        """(T, 3) x, y, unwrapped yaw at the given times (s), vectorised: what the mocap
        bodies follow each physics step (interpolated between these samples)."""
        t = np.asarray(times, dtype=float)
        s = np.interp(t, self.t, self.s)
        l = np.interp(t, self.t, self.l)
        xy = self.ref.positions(s, l)
        # Heading along the motion, from the velocity over +-1 ms.
        h = 1e-3
        fwd = self.ref.positions(np.interp(t + h, self.t, self.s), np.interp(t + h, self.t, self.l))
        back = self.ref.positions(np.interp(t - h, self.t, self.s), np.interp(t - h, self.t, self.l))
        vel = (fwd - back) / (2 * h)
        moving = np.hypot(vel[:, 0], vel[:, 1]) > 0.05
        yaw = np.full(len(t), self.static_yaw)
        if moving.any():
            heading = np.arctan2(vel[:, 1], vel[:, 0])
            # Stand-still samples keep the last heading of motion (before any motion: static yaw).
            last = np.maximum.accumulate(np.where(moving, np.arange(len(t)), -1))
            yaw = np.where(last >= 0, heading[np.maximum(last, 0)], self.static_yaw)
        return np.column_stack([xy, np.unwrap(yaw)])

    def sl(self, t: float) -> tuple[float, float]:
        return float(np.interp(t, self.t, self.s)), float(np.interp(t, self.t, self.l))

    def position(self, t: float) -> np.ndarray:
        """(2,) world xy of the box centre, m, at time t, s."""
        s, l = self.sl(t)
        return self.ref.position(s, l)

    def velocity(self, t: float) -> np.ndarray:
        """(2,) world velocity, m/s: the derivative of the interpolated motion (0 when held)."""
        if t < self.t[0] or t > self.t[-1] or len(self.t) == 1:
            return np.zeros(2)
        i = min(int(np.searchsorted(self.t, t, side="right")) - 1, len(self.t) - 2)
        dt = self.t[i + 1] - self.t[i]
        ds = (self.s[i + 1] - self.s[i]) / dt
        dl = (self.l[i + 1] - self.l[i]) / dt
        s, l = self.sl(t)
        # Chain rule through position(s, l): numerical partials (exact on straight lines).
        h = 1e-3
        ps = (self.ref.position(s + h, l) - self.ref.position(s - h, l)) / (2 * h)
        pl = (self.ref.position(s, l + h) - self.ref.position(s, l - h)) / (2 * h)
        return ps * ds + pl * dl

    def yaw(self, t: float) -> float:
        """Heading, rad: along the motion; before moving the spec's yaw, after stopping the last heading."""
        return self.yaw_with(t, self.velocity(t))

    def yaw_with(self, t: float, v: np.ndarray) -> float:
        """`yaw(t)` given v = velocity(t) (2,) m/s, for callers that already have it."""
        if np.hypot(*v) > 0.05:
            return math.atan2(v[1], v[0])
        n = len(self._seg_heading)
        if n == 0:
            return self.static_yaw
        i = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, n - 1))
        for j in range(i, -1, -1):
            if self._seg_heading[j] is not None and self.t[j] < t:
                return self._seg_heading[j]
        return self.static_yaw


def actor_body_xml(index: int, kind: str, pos: np.ndarray, yaw: float,
                   size: tuple[float, float, float] | None = None, own_materials: bool = False) -> str:
    """A mocap body (frame: footprint centre on the ground, x along the actor's heading)
    with its collision box and visual geoms. size: (L, W, H), m (None: the class's);
    own_materials: the coloured parts use act<index>_<role> (actor_materials_xml) instead
    of the shared act_<role>."""
    L, W, H = ACTOR_SIZES[kind] if size is None else size
    col = (f'<geom name="actor{index}_box" type="box" size="{L / 2} {W / 2} {H / 2}" pos="0 0 {H / 2}" '
           f'contype="{BIT_ACTOR}" conaffinity="{BIT_EGO}" rgba="1 0 0 0" group="3"/>')
    vis = _visual_geoms(kind, L, W, H, f"act{index}_" if own_materials else "act_")
    q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    return (f'<body name="actor{index}" mocap="true" pos="{pos[0]} {pos[1]} 0" '
            f'quat="{q[0]} {q[1]} {q[2]} {q[3]}">{col}{vis}</body>')


ACTOR_MATERIALS = """
<material name="act_car" rgba="0.72 0.10 0.10 1" specular="0.4"/>
<material name="act_truck" rgba="0.90 0.90 0.92 1" specular="0.2"/>
<material name="act_truck_cab" rgba="0.10 0.35 0.20 1" specular="0.3"/>
<material name="act_bus" rgba="0.95 0.70 0.10 1" specular="0.3"/>
<material name="act_moto" rgba="0.20 0.20 0.22 1" specular="0.5"/>
<material name="act_bike" rgba="0.10 0.45 0.80 1" specular="0.3"/>
<material name="act_skin" rgba="0.85 0.65 0.50 1"/>
<material name="act_shirt" rgba="0.85 0.30 0.60 1"/>
<material name="act_trousers" rgba="0.15 0.18 0.35 1"/>
<material name="act_glass" rgba="0.10 0.12 0.16 1" specular="0.7"/>
<material name="act_tyre" rgba="0.04 0.04 0.04 1"/>
"""


def _g(typ: str, size: str, pos: str, mat: str, extra: str = "") -> str:
    return (f'<geom type="{typ}" size="{size}" pos="{pos}" material="{mat}" contype="0" conaffinity="0" '
            f'group="1" {extra}/>')


def _wheels(xs: list[float], half_w: float, r: float, width: float) -> str:
    out = []
    for x in xs:
        for y in (half_w - width / 2, -half_w + width / 2):
            out.append(_g("cylinder", f"{r} {width / 2}", f"{x} {y} {r}", "act_tyre", 'euler="1.5708 0 0"'))
    return "".join(out)


def actor_materials_xml(index: int, colours: dict[str, tuple[float, float, float]]) -> str:
    """Materials act<index>_<role> of one actor's coloured parts (glass and tyres stay shared)."""
    spec = {"car": 0.4, "truck": 0.2, "truck_cab": 0.3, "bus": 0.3, "moto": 0.5, "bike": 0.3}
    out = []
    for role, rgb in colours.items():
        extra = f' specular="{spec[role]}"' if role in spec else ""
        rgba = f"{rgb[0]:.3f} {rgb[1]:.3f} {rgb[2]:.3f} 1"
        out.append(f'<material name="act{index}_{role}" rgba="{rgba}"{extra}/>')
    return "".join(out)


def _visual_geoms(kind: str, L: float, W: float, H: float, prefix: str = "act_") -> str:
    """The visual geoms of a kind at size L x W x H (m); coloured parts use materials
    prefix + role, glass and tyres the shared act_glass / act_tyre. People and two-wheelers
    scale with H and W relative to their class size (exactly 1 at the class size)."""
    def m(role: str) -> str:
        return prefix + role

    _, W0, H0 = ACTOR_SIZES[kind]
    h, w = H / H0, W / W0
    if kind == "car":
        return (_g("box", f"{L / 2} {W / 2} {0.3}", f"0 0 {0.3 + 0.3}", m("car"))
                + _g("box", f"{L * 0.27} {W / 2 - 0.08} {(H - 0.9) / 2}",
                     f"{-0.1 * L} 0 {0.9 + (H - 0.9) / 2}", "act_glass")
                + _wheels([-L * 0.3, L * 0.3], W / 2, 0.33, 0.22))
    if kind == "truck":
        cab = 2.0
        return (_g("box", f"{cab / 2} {W / 2} {H * 0.4}", f"{L / 2 - cab / 2} 0 {0.5 + H * 0.4}",
                   m("truck_cab"))
                + _g("box", f"{(L - cab - 0.2) / 2} {W / 2} {(H - 0.9) / 2}",
                     f"{-L / 2 + (L - cab - 0.2) / 2} 0 {0.9 + (H - 0.9) / 2}", m("truck"))
                + _wheels([-L * 0.35, -L * 0.2, L * 0.35], W / 2, 0.5, 0.35))
    if kind == "bus":
        return (_g("box", f"{L / 2} {W / 2} {(H - 0.4) / 2}", f"0 0 {0.4 + (H - 0.4) / 2}", m("bus"))
                + _g("box", f"{L / 2 - 0.3} {W / 2 + 0.01} 0.45", f"0 0 {H * 0.62}", "act_glass")
                + _wheels([-L * 0.3, L * 0.32], W / 2, 0.5, 0.3))
    if kind == "motorcycle":
        return (_g("box", f"{L * 0.3} {0.15 * w} {0.2 * h}", f"0 0 {0.6 * h}", m("moto"))
                + _g("cylinder", "0.32 0.06", f"{L / 2 - 0.32} 0 0.32", "act_tyre", 'euler="1.5708 0 0"')
                + _g("cylinder", "0.32 0.06", f"{-L / 2 + 0.32} 0 0.32", "act_tyre", 'euler="1.5708 0 0"')
                + _g("capsule", f"{0.18 * w} {0.25 * h}", f"-0.1 0 {1.05 * h}", m("trousers"))
                + _g("sphere", f"{0.15 * h}", f"-0.05 0 {1.38 * h}", m("moto")))
    if kind == "cyclist":
        return (_g("cylinder", "0.34 0.03", f"{L / 2 - 0.34} 0 0.34", "act_tyre", 'euler="1.5708 0 0"')
                + _g("cylinder", "0.34 0.03", f"{-L / 2 + 0.34} 0 0.34", "act_tyre", 'euler="1.5708 0 0"')
                + _g("box", f"{L * 0.3} 0.03 0.04", "0 0 0.55", m("bike"))
                + _g("capsule", f"{0.08 * w} {0.35 * h}", f"0 {0.12 * w} {0.6 * h}", m("trousers"))
                + _g("capsule", f"{0.08 * w} {0.35 * h}", f"0 {-0.12 * w} {0.6 * h}", m("trousers"))
                + _g("capsule", f"{0.17 * w} {0.22 * h}", f"-0.05 0 {1.22 * h}", m("bike"))
                + _g("sphere", f"{0.12 * h}", f"0.05 0 {1.6 * h}", m("skin")))
    if kind == "pedestrian":
        return (_g("capsule", f"{0.08 * w} {0.38 * h}", f"0 {0.1 * w} {0.45 * h}", m("trousers"))
                + _g("capsule", f"{0.08 * w} {0.38 * h}", f"0 {-0.1 * w} {0.45 * h}", m("trousers"))
                + _g("capsule", f"{0.18 * w} {0.2 * h}", f"0 0 {1.15 * h}", m("shirt"))
                + _g("sphere", f"{0.12 * h}", f"0 0 {1.6 * h}", m("skin")))
    raise WorldError(f"no shape for actor kind {kind!r}")
