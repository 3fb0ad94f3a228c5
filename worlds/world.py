"""A running world: the MuJoCo model of a layout with the ego car, its actors and cameras.

`build_world` validates everything (the world: a preset name or a mapping, worlds/spec.py;
route, actor specs, waypoints inside the ground area) before it compiles anything, so bad
input raises WorldError and nothing half-built exists. `World.step` advances one physics step (2 ms).
"""

from __future__ import annotations

import functools
import math
import numbers
from dataclasses import dataclass

import mujoco
import numpy as np

from bridgead.interface import GroundTruth
from controllers.interface import Actuation, VehicleState
from worlds.actors import ACTOR_MATERIALS, ActorSpec, ActorTrack, actor_body_xml, actor_materials_xml
from worlds.appearance import CLASSIC, Appearance, actor_look
from worlds.appearance_mjcf import world_look
from worlds.builder import EGO_CONTACT_SENSOR, TIMESTEP, build_mjcf
from worlds.cameras import calibration as rig_calibration
from worlds.cameras import camera_xml
from worlds.collision import SCENERY_ID, Collision, ContactMonitor
from worlds.errors import PhysicsDivergence, WorldError
from worlds.geometry import Path
from worlds.layouts import WorldLayout, build_layout
from worlds.scenery import Scenery, actor_keep_clear, scenery_for_world
from worlds.scenery_mjcf import scenery_mjcf
from worlds.spec import PRESETS, WorldSpec, WorldSpecError, parse_world
from worlds.vehicle import Car, VehicleParams

WORLD_NAMES: tuple[str, ...] = tuple(PRESETS)   # the presets; any mapping of worlds/spec.py is a world too
DEFAULT_RENDER_SIZE = (704, 256)
ACTOR_TABLE_DT = 0.005  # s between precomputed actor poses (linear in between)
MAP_RANGE = (60.0, 40.0)  # ground-truth map crop in the ego frame: |x| <= 60 m, |y| <= 40 m

_UNSTABLE = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
             mujoco.mjtWarning.mjWARN_BADQVEL)
_UNSTABLE_SLICE = slice(min(int(w) for w in _UNSTABLE), max(int(w) for w in _UNSTABLE) + 1)
assert _UNSTABLE_SLICE.stop - _UNSTABLE_SLICE.start == len(_UNSTABLE)  # adjacent in mjtWarning
# Up to this many actors are moved with scalar math per step (cheaper than numpy on a
# handful of values; the same operations, so the same bits); more take the vectorised path.
_SCALAR_ACTORS = 4
# Extra distance, m, on top of the ego's and an actor's bounding radii below which a classic
# world scans MuJoCo's contact list for an ego-actor contact (covers suspension travel).
_CONTACT_SLACK = 1.0


@dataclass(frozen=True)
class ActorState:
    """One actor now: box centre (x, y, z) world m, yaw rad, world velocity (vx, vy) m/s, size m."""

    actor_id: int
    kind: str
    target: bool
    x: float
    y: float
    z: float
    yaw: float
    vx: float
    vy: float
    length: float
    width: float
    height: float


@functools.lru_cache(maxsize=16)  # bounded: drawn worlds differ per scenario (a layout is 1-4 MB)
def _cached_layout(spec: WorldSpec) -> WorldLayout:
    return build_layout(spec)


def _layout(world: str | WorldSpec | dict) -> WorldLayout:
    """The static layout of a world (a preset name, a world mapping or a WorldSpec), built
    once per process and spec (the last 16 specs) and shared by its worlds (treat `World.map`, `World.route`
    and `World.layout` as read-only). Raises WorldError naming a bad field."""
    try:
        spec = parse_world(world)
    except WorldSpecError as exc:
        raise WorldError(f"world: {exc}" if exc.field else str(exc)) from None
    return _cached_layout(spec)


def validate_actors(layout: WorldLayout, actors: list[ActorSpec]) -> list[ActorSpec]:
    """Check every spec and waypoint; assign missing ids (1, 2, ...). Raises WorldError."""
    out: list[ActorSpec] = []
    used: set[int] = set()
    for i, spec in enumerate(actors):
        if not isinstance(spec, ActorSpec):
            raise WorldError(f"actor {i}: expected an ActorSpec, got {type(spec).__name__}")
        spec.validate(i)
        for j, (t, s, l) in enumerate(spec.waypoints):
            xy = layout.reference_line.position(float(s), float(l))
            if not layout.inside(xy):
                x0, y0, x1, y1 = layout.bounds
                raise WorldError(
                    f"actor {i} ({spec.kind}): waypoint {j} [t={t}, s={s}, l={l}] maps to world "
                    f"({xy[0]:.1f}, {xy[1]:.1f}) m, outside the ground area of world {layout.name!r} "
                    f"(x {x0:.0f}..{x1:.0f}, y {y0:.0f}..{y1:.0f})")
        if spec.actor_id is not None:
            if spec.actor_id in used:
                raise WorldError(f"actor {i}: duplicate actor_id {spec.actor_id}")
            used.add(int(spec.actor_id))
    next_id = 1
    for spec in actors:
        if spec.actor_id is None:
            while next_id in used:
                next_id += 1
            spec = ActorSpec(spec.kind, list(spec.waypoints), spec.yaw, spec.target, next_id)
            used.add(next_id)
        out.append(spec)
    return out


def build_world(name: str | WorldSpec | dict, route: str | None = None, actors: list[ActorSpec] | tuple = (),
                ego_speed: float = 0.0, render_size: tuple[int, int] | None = DEFAULT_RENDER_SIZE,
                vehicle: VehicleParams | None = None, appearance: Appearance | None = None,
                keep_clear: np.ndarray | None = None) -> World:
    """Build a world (a preset name of WORLD_NAMES, a world mapping or a WorldSpec:
    worlds/spec.py) with the ego on `route` (default: the world's default route) at
    `ego_speed` m/s, scripted actors and, unless render_size (W, H) is None, the
    six-camera rig. appearance: how it looks (worlds.appearance; None: classic).
    keep_clear: (K, 2) reference-line (s, l) points, m, that scenery keeps clear of
    (worlds.scenery.actor_keep_clear; None: the actors' waypoint paths). Raises WorldError
    naming any problem."""
    layout = _layout(name)
    route_name = layout.default_route if route is None else route
    if route_name not in layout.routes:
        raise WorldError(f"world {layout.name!r} has no route {route_name!r}; "
                         f"routes: {', '.join(layout.routes)}")
    real = isinstance(ego_speed, numbers.Real) and not isinstance(ego_speed, bool)
    if not (real and math.isfinite(ego_speed) and 0.0 <= ego_speed <= 60.0):
        raise WorldError(f"ego_speed must be a number in [0, 60] m/s, got {ego_speed!r}")
    if render_size is not None:
        try:
            w, h = (int(v) for v in render_size)
        except (TypeError, ValueError):
            raise WorldError(f"render_size must be (width, height) or None, got {render_size!r}") from None
        if not (16 <= w <= 4096 and 16 <= h <= 2048):  # six heights stack in one GL buffer
            raise WorldError(f"render_size {render_size} out of range (width 16..4096, height 16..2048)")
        render_size = (w, h)
    specs = validate_actors(layout, list(actors))
    if appearance is not None and not isinstance(appearance, Appearance):
        raise WorldError(f"appearance must be a worlds.appearance.Appearance, "
                         f"got {type(appearance).__name__}")
    if keep_clear is not None:
        try:
            keep_clear = np.asarray(keep_clear, dtype=float).reshape(-1, 2)
        except (TypeError, ValueError):
            raise WorldError("keep_clear must be an array of (s, l) points, shape (K, 2)") from None
        if not np.all(np.isfinite(keep_clear)):
            raise WorldError("keep_clear contains NaN or infinite values")
    return World(layout, route_name, specs, float(ego_speed), render_size, vehicle or VehicleParams(),
                 appearance or CLASSIC, keep_clear)


_SCENERY_XML: dict[tuple[str, bool], tuple[str, str]] = {}


def _scenery_xml(scenery: Scenery, visuals: bool) -> tuple[str, str]:
    """The scenery's MJCF, built once per (scenery, visuals) and process (a few tens of ms)."""
    key = (scenery.key, visuals)
    if key not in _SCENERY_XML:
        if len(_SCENERY_XML) >= 16:
            _SCENERY_XML.pop(next(iter(_SCENERY_XML)))
        _SCENERY_XML[key] = scenery_mjcf(scenery, visuals)
    return _SCENERY_XML[key]


class World:
    """See docs/internal_apis.md ("worlds"). Times s, lengths m, angles rad."""

    def __init__(self, layout: WorldLayout, route_name: str, actors: list[ActorSpec], ego_speed: float,
                 render_size: tuple[int, int] | None, params: VehicleParams,
                 appearance: Appearance = CLASSIC, keep_clear: np.ndarray | None = None):
        self.layout = layout
        self.name = layout.name
        self.route_name = route_name
        self.route: Path = layout.routes[route_name]
        self.reference_line: Path = layout.reference_line
        self.map = layout.map
        self.ego_speed = ego_speed
        self.render_size = render_size
        self.params = params
        self.specs = actors
        self.appearance = appearance
        looks = [actor_look(appearance, int(spec.actor_id), spec.kind) for spec in actors]
        self.tracks = [ActorTrack(spec, layout.reference_line, None if look is None else look.size)
                       for spec, look in zip(actors, looks, strict=True)]
        bodies = "".join(actor_body_xml(i, spec.kind, tr.position(0.0), tr.yaw(0.0),
                                        None if look is None else tr.size, own_materials=look is not None)
                         for i, (spec, tr, look) in enumerate(zip(actors, self.tracks, looks, strict=True)))
        actor_assets = (ACTOR_MATERIALS if actors else "") + "".join(
            actor_materials_xml(i, look.colours) for i, look in enumerate(looks) if look is not None)
        visuals = render_size is not None
        self.scenery: Scenery | None = None
        scenery_xml = None
        if not appearance.classic:
            sl = keep_clear if keep_clear is not None else actor_keep_clear([s.waypoints for s in actors])
            keep_xy = layout.reference_line.positions(sl[:, 0], sl[:, 1]) if len(sl) else np.zeros((0, 2))
            s_route = np.arange(0.0, min(float(self.route.s_end), 250.0), 10.0)
            route_xy = self.route.positions(s_route, np.zeros_like(s_route))
            self.scenery = scenery_for_world(layout, appearance.scenery_seed, keep_xy, route_xy)
            scenery_xml = _scenery_xml(self.scenery, visuals)
        self.look = world_look(layout, appearance, scenery_xml, visuals)
        cams = camera_xml(*render_size) if render_size else ""
        xml = build_mjcf(layout, params, (0.0, 0.0, 0.0), camera_xml=cams, actor_bodies=bodies,
                         actor_assets=actor_assets, render_size=self._buffer_size(),
                         visuals=visuals, look=self.look)
        self.xml = xml
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.car = Car(self.model, self.data, params)
        self._mocap = np.array([int(self.model.body_mocapid[self.model.body(f"actor{i}").id])
                                for i in range(len(actors))], dtype=int)
        # A live view of the unstable-state warnings' counters (read every step).
        self._unstable_counts = self.data.warning.number[_UNSTABLE_SLICE]
        self.contacts = ContactMonitor(self.model, actors, scenery_kinds=tuple(
            it.kind for it in self.scenery.items) if self.scenery is not None else ())
        # Non-classic worlds count the ego body's contacts in a sensor: no scan without one.
        self._touch = -1 if self.look is None else int(self.model.sensor(EGO_CONTACT_SENSOR).adr[0])
        self._sensordata = self.data.sensordata
        self._build_pose_table()
        assert np.array_equal(self._mocap, np.arange(len(actors)))
        self._mocap_pos, self._mocap_quat = self.data.mocap_pos, self.data.mocap_quat
        # Flat views of the same memory for the scalar writes: actor j at 3j (pos) and 4j (quat).
        # (MjData's arrays are C-contiguous, so reshape gives views, not copies.)
        assert self._mocap_pos.flags.c_contiguous and self._mocap_quat.flags.c_contiguous
        self._mocap_pos_flat = self._mocap_pos.reshape(-1)
        self._mocap_quat_flat = self._mocap_quat.reshape(-1)
        self.collision: Collision | None = None
        self._renderer = None
        self.dt = float(self.model.opt.timestep)
        assert abs(self.dt - TIMESTEP) < 1e-12
        self.reset()
        self._contact_gate()

    def _contact_gate(self) -> None:
        """How `advance` decides to scan the contact list (which costs more than the rest of
        the collision check): "touch" (worlds with a contact sensor on the ego body: scan
        when it reads a touch), "never" (no actors and no scenery: nothing to hit) or "near"
        (classic worlds: scan when some actor's bounding sphere, grown by _CONTACT_SLACK,
        reaches the ego's at the step's start, where MuJoCo finds the step's contacts). A
        skipped scan is one that would have found nothing: results do not change."""
        if self._touch >= 0:
            self._gate = "touch"
            return
        if not self.tracks:
            self._gate = "never"
            return
        self._gate = "near"
        m, d = self.model, self.data     # after reset: poses of the placed car and actors
        is_ego, actor_of = self.contacts.is_ego, self.contacts.actor_of
        collides = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
        reach = np.linalg.norm(d.geom_xpos - d.xpos[m.geom_bodyid], axis=1) + m.geom_rbound + m.geom_margin
        ego = is_ego & collides
        # Bounding radius about the ego body's origin (the free joint position, read per step).
        r_ego = float(np.max(np.linalg.norm(d.geom_xpos[ego] - d.xpos[self.car.body_id], axis=1)
                             + m.geom_rbound[ego] + m.geom_margin[ego]))
        r_actor = [float(np.max(reach[(actor_of == j) & collides], initial=0.0))
                   for j in range(len(self.tracks))]
        self._reach2 = [(r_ego + r + _CONTACT_SLACK) ** 2 for r in r_actor]

    def _buffer_size(self) -> tuple[int, int] | None:
        if self.render_size is None:
            return None
        w, h = self.render_size
        return w, h * 6  # the renderer stacks six viewports in one offscreen buffer

    # --- time -----------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def reset(self) -> VehicleState:
        """Ego at s = 0, l = 0 of its route heading along it at ego_speed; actors at t = 0."""
        p0 = self.route.position(0.0, 0.0)
        start = VehicleState(x=float(p0[0]), y=float(p0[1]), yaw=self.route.heading_at(0.0),
                             vx=self.ego_speed)
        return self.place_ego(start)

    def place_ego(self, state: VehicleState) -> VehicleState:
        """Reset the simulation with the ego at `state` (its t becomes the world time)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.time = float(state.t)
        self.car.place(state)
        self._move_actors(self.data.time)
        mujoco.mj_forward(self.model, self.data)
        self.collision = None
        self._prev_ego_v = self.car.velocity_world()
        return self.car.state()

    def _build_pose_table(self) -> None:
        """Sample every actor's motion every ACTOR_TABLE_DT s up to its last waypoint (held
        after): per step the mocap poses are then one vectorised interpolation."""
        t_end = max([float(tr.t[-1]) for tr in self.tracks] + [0.0]) + ACTOR_TABLE_DT
        self._table_t = np.arange(0.0, t_end + ACTOR_TABLE_DT, ACTOR_TABLE_DT)
        self._k_max = len(self._table_t) - 1.000001
        self._actor_xy: list = [(0.0, 0.0)] * len(self.tracks)  # where _move_actors put them, m
        if self.tracks:
            self._table = np.stack([tr.pose_table(self._table_t) for tr in self.tracks])  # (N, T, 3)
            # The same samples as Python floats, one row (x0, y0, yaw0, x1, ...) per time.
            self._rows = self._table.transpose(1, 0, 2).reshape(len(self._table_t), -1).tolist()

    def _move_actors(self, t: float) -> None:
        if not self.tracks:
            return
        k = min(max(t / ACTOR_TABLE_DT, 0.0), self._k_max)
        i = int(k)
        f = k - i
        # The actors are the model's only mocap bodies, in order: plain slices of cached views.
        if len(self.tracks) <= _SCALAR_ACTORS:
            # Element by element what the vectorised path computes: a * (1 - f) + b * f.
            g = 1.0 - f
            a, b = self._rows[i], self._rows[i + 1]
            pos, quat, xy = self._mocap_pos_flat, self._mocap_quat_flat, self._actor_xy
            for j in range(len(self.tracks)):
                o = 3 * j
                x = a[o] * g + b[o] * f
                y = a[o + 1] * g + b[o + 1] * f
                half = (a[o + 2] * g + b[o + 2] * f) / 2
                pos[o] = x
                pos[o + 1] = y
                quat[4 * j] = math.cos(half)
                quat[4 * j + 3] = math.sin(half)
                xy[j] = (x, y)
            return
        pose = self._table[:, i] * (1.0 - f) + self._table[:, i + 1] * f  # (N, 3)
        half = pose[:, 2] / 2
        self._mocap_pos[:, :2] = pose[:, :2]
        self._mocap_quat[:, 0] = np.cos(half)
        self._mocap_quat[:, 3] = np.sin(half)
        self._actor_xy = pose[:, :2].tolist()

    def step(self, actuation: Actuation) -> VehicleState:
        """One physics step of dt holding `actuation`; the ego's state after it. Raises
        PhysicsDivergence on instability."""
        self.advance(actuation)
        return self.car.state()

    def advance(self, actuation: Actuation) -> None:
        """`step` without reading the ego's state back (a closed loop needs it only at its
        control steps: reading it costs as much as a third of the step's Python work)."""
        d, car = self.data, self.car
        t = d.time
        car.apply(actuation, self.dt)  # actuators and the drag / rolling-resistance force
        scan = self.collision is None and self._gate != "never"
        if scan and self._gate == "near":
            # MuJoCo finds this step's contacts at the poses now: an actor out of reach cannot touch.
            ex, ey = car._pos_view.tolist()
            scan = False
            for (ax, ay), r2 in zip(self._actor_xy, self._reach2, strict=True):
                dx, dy = ax - ex, ay - ey
                if dx * dx + dy * dy < r2:
                    scan = True
                    break
        v_before = car._vel_view.tolist() if scan else None   # (vx, vy) m/s, world, before the step
        mujoco.mj_step(self.model, d)  # contacts use the actors' poses at t
        t_new = d.time
        vx, vy = car._vel_view.tolist()                       # read once for the check and the car
        # MuJoCo resets the data (time back to 0) when it finds a bad qpos / qvel / qacc and
        # counts a warning: a finite, sane speed and a time that advanced with no instability
        # warning is the cheap check every step; anything else is looked at closer.
        if not (math.isfinite(vx + vy) and abs(vx) < 200.0 and abs(vy) < 200.0 and t_new > t
                and not any(self._unstable_counts.tolist())):
            self._raise_divergence(t, vx, vy)
        self._move_actors(t_new)       # actors (and the next step's contacts) at the new time
        car.after_step(self.dt, (vx, vy))
        if scan and d.ncon and (self._gate == "near" or self._sensordata[self._touch] > 0):
            hit = self.contacts.first_ego_actor_contact(d)
            if hit is not None:
                self.collision = self._collision(hit, float(t), np.array(v_before))

    def _collision(self, hit: tuple[int, np.ndarray], t: float, v_before: np.ndarray) -> Collision:
        """The Collision of a contact `hit` (obstacle index, xy) found in the step from t (s),
        the ego moving at v_before (2,) m/s, world."""
        if hit[0] >= len(self.tracks):   # scenery: it stands still
            item = self.scenery.items[hit[0] - len(self.tracks)]
            return Collision(time=t, actor_id=SCENERY_ID, actor_kind=f"scenery:{item.kind}",
                             impact_speed=float(np.linalg.norm(v_before)),
                             ego_velocity=v_before, actor_velocity=np.zeros(2), position=hit[1])
        idx, pos = hit
        tr = self.tracks[idx]
        v_act = tr.velocity(t)
        return Collision(time=t, actor_id=int(tr.spec.actor_id), actor_kind=tr.spec.kind,
                         impact_speed=float(np.linalg.norm(v_before - v_act)),
                         ego_velocity=v_before, actor_velocity=v_act, position=pos)

    def run(self, actuation: Actuation, duration: float) -> VehicleState:
        """Step for `duration` s (a whole number of physics steps) holding `actuation`."""
        n = int(round(duration / self.dt))
        state = self.car.state()
        for _ in range(n):
            state = self.step(actuation)
        return state

    def _raise_divergence(self, t_before: float, vx: float, vy: float) -> None:
        """Raise PhysicsDivergence naming what went wrong in the step from t_before (s)
        that failed advance's cheap check; (vx, vy) m/s the ego's world velocity after it."""
        d = self.data
        for w in _UNSTABLE:
            if d.warning[w].number > 0:
                raise PhysicsDivergence(
                    f"MuJoCo reported {mujoco.mjtWarning(w).name} at t = {d.time:.3f} s "
                    f"in world {self.name!r}")
        if not (math.isfinite(float(d.qpos.sum())) and math.isfinite(float(d.qvel.sum()))):  # NaN propagates
            raise PhysicsDivergence(f"non-finite state at t = {d.time:.3f} s in world {self.name!r}")
        if abs(vx) >= 200.0 or abs(vy) >= 200.0:
            raise PhysicsDivergence(f"ego speed above 200 m/s at t = {d.time:.3f} s: the simulation blew up")
        if d.time <= t_before:
            raise PhysicsDivergence(f"MuJoCo reset the simulation at t = {t_before:.3f} s "
                                    f"in world {self.name!r} (unstable state)")

    # --- ego ------------------------------------------------------------------------
    def ego_state(self) -> VehicleState:
        return self.car.state()

    def wheel_speeds(self) -> np.ndarray:
        """(4,) wheel spin rates fl, fr, rl, rr, rad/s."""
        return self.car.wheel_speeds()

    def ego_velocity_world(self) -> np.ndarray:
        """(2,) m/s, world frame, of the rear-axle centre."""
        return self.car.velocity_world()

    def ego_acceleration(self) -> np.ndarray:
        """(2,) m/s^2 in the ego frame (longitudinal filtered, lateral v * yaw rate)."""
        st = self.car.state()
        return np.array([st.ax, st.vx * st.yaw_rate])

    def ego2world(self) -> np.ndarray:
        """(4, 4) ego (rear-axle centre on the ground) to world; planar (roll and pitch ignored)."""
        x, y, yaw = self.car.pose()
        c, s = math.cos(yaw), math.sin(yaw)
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        T[0, 3], T[1, 3] = x, y
        return T

    def ego_footprint(self) -> np.ndarray:
        """(4, 2) world corners of the ego's body outline, m."""
        p = self.params
        xs = (-p.rear_overhang, p.length - p.rear_overhang)
        ys = (-p.width / 2, p.width / 2)
        local = np.array([[xs[0], ys[0]], [xs[1], ys[0]], [xs[1], ys[1]], [xs[0], ys[1]]])
        T = self.ego2world()
        return local @ T[:2, :2].T + T[:2, 3]

    def is_offroad(self, footprint: np.ndarray | None = None) -> bool:
        """Whether any corner of the ego footprint lies outside the drivable area
        (footprint: ego_footprint() now, if the caller has it)."""
        corners = self.ego_footprint() if footprint is None else footprint
        return not bool(np.all(self.map.is_drivable(corners)))

    # --- actors ---------------------------------------------------------------------
    def actor_states(self) -> list[ActorState]:
        t = self.time
        out = []
        for tr in self.tracks:
            xy, v = tr.position(t), tr.velocity(t)
            L, W, H = tr.size
            out.append(ActorState(int(tr.spec.actor_id), tr.spec.kind, bool(tr.spec.target), float(xy[0]),
                                  float(xy[1]), H / 2, tr.yaw_with(t, v), float(v[0]), float(v[1]), L, W, H))
        return out

    def _track(self, actor_id: int) -> ActorTrack:
        for tr in self.tracks:
            if tr.spec.actor_id == actor_id:
                return tr
        raise WorldError(f"no actor with id {actor_id} in this world")

    def actor_future(self, actor_id: int, times) -> np.ndarray:
        """(len(times), 2) world xy, m, of an actor's scripted motion at absolute times (s)."""
        tr = self._track(actor_id)
        return np.array([tr.position(float(t)) for t in np.atleast_1d(times)]).reshape(-1, 2)

    def ground_truth(self, map_range: tuple[float, float] | None = MAP_RANGE) -> GroundTruth:
        """Actor boxes and map polylines in the ego frame now (predicted_xy None), and the
        roads' lane geometry. The map is cropped to |x| <= map_range[0], |y| <= map_range[1]
        m (None: uncropped)."""
        T = self.ego2world()
        R, t0 = T[:2, :2], T[:2, 3]
        _, _, ego_yaw = self.car.pose()
        states = self.actor_states()
        boxes = np.zeros((len(states), 7))
        vel = np.zeros((len(states), 2))
        for i, a in enumerate(states):
            xy = R.T @ (np.array([a.x, a.y]) - t0)
            yaw = math.atan2(math.sin(a.yaw - ego_yaw), math.cos(a.yaw - ego_yaw))
            boxes[i] = (xy[0], xy[1], a.z, a.length, a.width, a.height, yaw)
            vel[i] = R.T @ np.array([a.vx, a.vy])
        world2ego = np.linalg.inv(T)
        lines, classes = self.map.in_frame(world2ego)
        if map_range is not None:
            lines, classes = _crop(lines, classes, map_range)
        return GroundTruth(boxes=boxes, classes=[a.kind for a in states], velocities=vel,
                           ids=np.array([a.actor_id for a in states], dtype=int),
                           is_target=np.array([a.target for a in states], dtype=bool),
                           map_polylines=lines, map_classes=classes, predicted_xy=None,
                           lanes=self.layout.lanes)

    # --- cameras --------------------------------------------------------------------
    def render(self) -> dict[str, np.ndarray]:
        """{camera: (H, W, 3) uint8} of the six cameras now."""
        if self.render_size is None:
            raise WorldError("this world was built with render_size=None (physics only): it cannot render")
        if self._renderer is None:
            from worlds.render import RigRenderer
            self._renderer = RigRenderer(self.model, self.data, *self.render_size,
                                         fog=self.look is not None and self.look.fog)
        # mj_step leaves body poses of the step's start: bring them (and the cameras) to now.
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        return self._renderer.render()

    def calibration(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """{camera: (K (3, 3), cam2ego (4, 4))} at the render size."""
        if self.render_size is None:
            raise WorldError("this world was built with render_size=None: it has no cameras")
        return rig_calibration(*self.render_size)

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Free the GL context (if one was made). The world can still step afterwards."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _crop(lines: list[np.ndarray], classes: list[str], rng: tuple[float, float]
          ) -> tuple[list[np.ndarray], list[str]]:
    """Keep the runs of each polyline that lie inside |x| <= rng[0], |y| <= rng[1]."""
    out, cls = [], []
    for line, c in zip(lines, classes, strict=True):
        inside = (np.abs(line[:, 0]) <= rng[0]) & (np.abs(line[:, 1]) <= rng[1])
        if not inside.any():
            continue
        edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            if b - a >= 2:
                out.append(line[a:b])
                cls.append(c)
    return out, cls
