"""The physical ego car: its MJCF, its actuation (steering / acceleration requests to
actuator commands) and its state readout at the rear-axle centre.

The chassis body frame is the ego frame: origin at the rear-axle centre on the ground,
x forward, y left, z up, so the free joint's position is the rear-axle pose.

Wheels are spheres for contact (a cylinder's rim edges make it bounce and chatter on a
plane) with a visual cylinder; each spins on a hinge, the front ones hang from a steering
knuckle on a vertical hinge driven by a position actuator. Drive torque is a motor on each
wheel (all-wheel drive, power-limited); the brake is a velocity actuator towards zero
wheel speed whose gain and force range are set every step (a Coulomb-like brake that the
implicit integrator keeps stable and that holds the car at standstill).
Collision bits keep the car's own geoms from touching each other (and <exclude> says so too).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from controllers.interface import Actuation, VehicleState

# Collision bit masks (contype / conaffinity): the tyres touch the ground only; the body
# touches the ground and the actors; actors touch the body only; the car's parts never
# touch each other. (The tyre spheres stand 0.2 m out of the body's sides, wider than
# real tyres: letting them hit actors would count near misses as collisions.)
BIT_GROUND, BIT_EGO, BIT_ACTOR, BIT_TYRE = 1, 2, 4, 8
# Scenery colliders (worlds.scenery_mjcf) touch the ego's body only, as actors do.
BIT_SCENERY = 16
GRAVITY = 9.81


@dataclass(frozen=True)
class VehicleParams:
    """A mid-size saloon. Lengths m, masses kg, inertias kg m^2, torques N m, power W."""

    mass: float = 1500.0              # total, wheels included
    length: float = 4.5
    width: float = 1.85
    height: float = 1.5
    wheelbase: float = 2.7
    track: float = 1.6
    rear_overhang: float = 0.85       # rear bumper behind the rear axle
    cog_to_rear: float = 1.55         # CoM ahead of the rear axle (about 57 % front load)
    cog_height: float = 0.55
    yaw_inertia: float = 2600.0       # Izz of the whole car
    pitch_inertia: float = 2500.0
    roll_inertia: float = 600.0
    wheel_radius: float = 0.33
    wheel_mass: float = 20.0
    knuckle_mass: float = 5.0
    wheel_width: float = 0.22
    tyre_friction: float = 1.0        # dry asphalt
    spring_front: float = 35000.0     # N/m per corner (body bounce about 1.4 Hz)
    spring_rear: float = 30000.0      # N/m per corner
    damper: float = 3000.0            # N s/m per corner
    max_steer: float = 0.6            # bicycle-equivalent front road-wheel angle, rad
    max_steer_rate: float = 0.8       # rad/s (about 690 deg/s at the steering wheel, ratio 15)
    steer_kp: float = 8000.0          # N m / rad, knuckle position servo
    steer_kv: float = 300.0           # N m s / rad
    max_power: float = 110e3          # W, drive
    max_drive_accel: float = 4.0      # m/s^2, request clip
    max_brake_decel: float = 10.0     # m/s^2, request clip (full braking)
    brake_front_share: float = 0.7
    brake_kv: float = 3000.0          # N m s / rad, the brake's slope near zero wheel speed
    drag_area: float = 0.66           # Cd * A, m^2 (0.3 * 2.2)
    air_density: float = 1.2          # kg/m^3
    rolling_coeff: float = 0.012      # rolling resistance / weight

    @property
    def chassis_mass(self) -> float:
        return self.mass - 4 * self.wheel_mass - 2 * self.knuckle_mass

    @property
    def wheel_spin_inertia(self) -> float:
        return 0.5 * self.wheel_mass * self.wheel_radius ** 2

    @property
    def effective_mass(self) -> float:
        """Mass plus the wheels' rotational inertia seen at the contact, kg."""
        return self.mass + 4 * self.wheel_spin_inertia / self.wheel_radius ** 2


WHEELS = ("fl", "fr", "rl", "rr")
_NO_TORQUE = (0.0, 0.0, 0.0, 0.0)


def ackermann(delta: float, p: VehicleParams) -> tuple[float, float]:
    """Left and right road-wheel angles, rad, for a bicycle-equivalent angle delta (rad)."""
    return _ackermann(math.tan(delta), p.wheelbase, p.track / 2)


def _ackermann(t: float, wheelbase: float, half_track: float) -> tuple[float, float]:
    """`ackermann` from tan(delta) and the car's wheelbase and half track, m."""
    return (math.atan(wheelbase * t / (wheelbase - half_track * t)),
            math.atan(wheelbase * t / (wheelbase + half_track * t)))


def _yaw(w: float, x: float, y: float, z: float) -> float:
    """Yaw, rad, of a body whose orientation is the unit quaternion (w, x, y, z)."""
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _world_yaw_rate(w: float, x: float, y: float, z: float, o0: float, o1: float, o2: float) -> float:
    """rad/s about the world z axis from the body-frame angular velocity (o0, o1, o2): the
    third row of the body rotation (quaternion w, x, y, z) times it."""
    return 2 * (x * z - w * y) * o0 + 2 * (y * z + w * x) * o1 + (1 - 2 * (x * x + y * y)) * o2


def bicycle_angle(left: float, right: float, p: VehicleParams) -> float:
    """The bicycle-equivalent angle, rad, from the two road-wheel angles (mean of both inverses)."""
    half = p.track / 2
    tl, tr = math.tan(left), math.tan(right)
    dl = math.atan(p.wheelbase * tl / (p.wheelbase + half * tl))
    dr = math.atan(p.wheelbase * tr / (p.wheelbase - half * tr))
    return 0.5 * (dl + dr)


def car_body_xml(p: VehicleParams, pos: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 extra: str = "", name: str = "ego") -> str:
    """The <body> of the car with free joint, chassis, wheels and `extra` (cameras) inside."""
    r = p.wheel_radius
    cx = p.length / 2 - p.rear_overhang          # chassis box centre, ahead of the rear axle
    body_z0, body_z1 = 0.30, 1.0                 # lower body from sill to belt line, m
    cabin_z1 = p.height
    cg = (p.cog_to_rear, 0.0, p.cog_height)
    half = p.track / 2
    col = f'contype="{BIT_EGO}" conaffinity="{BIT_GROUND}"'
    tyre_col = f'contype="{BIT_TYRE}" conaffinity="{BIT_GROUND}"'
    vis = 'contype="0" conaffinity="0" group="1" mass="0"'
    wheels = []
    front_share = p.cog_to_rear / p.wheelbase
    for w in WHEELS:
        x = p.wheelbase if w[0] == "f" else 0.0
        y = half if w[1] == "l" else -half
        # Suspension: a vertical slide per corner whose spring carries the corner's sprung
        # load at zero deflection (springref), so the car rests at its design height.
        share = front_share if w[0] == "f" else 1.0 - front_share
        k = p.spring_front if w[0] == "f" else p.spring_rear
        load = p.chassis_mass * share / 2 * GRAVITY
        susp = (f'<joint name="{name}_susp_{w}" type="slide" axis="0 0 1" stiffness="{k}" '
                f'springref="{-load / k:.6f}" damping="{p.damper}" range="-0.1 0.1"/>')
        wheel = (
            f'<body name="{name}_wheel_{w}" pos="0 0 0">'
            + (susp if w[0] == "r" else "") +
            f'<joint name="{name}_spin_{w}" type="hinge" axis="0 1 0" damping="0.01"/>'
            f'<inertial pos="0 0 0" mass="{p.wheel_mass}" diaginertia="{0.6 * p.wheel_spin_inertia:.4f} '
            f'{p.wheel_spin_inertia:.4f} {0.6 * p.wheel_spin_inertia:.4f}"/>'
            f'<geom name="{name}_tyre_{w}" type="sphere" size="{r}" {tyre_col} condim="3" '
            f'friction="{p.tyre_friction} 0.005 0.0001" rgba="0 0 0 0" group="3"/>'
            f'<geom type="cylinder" size="{r} {p.wheel_width / 2}" euler="1.5708 0 0" {vis} material="tyre"/>'
            f'<geom type="box" size="{r * 0.55} {p.wheel_width / 2 + 0.005} 0.04" {vis} material="rim"/>'
            f'</body>')
        if w[0] == "f":
            wheels.append(
                f'<body name="{name}_knuckle_{w}" pos="{x} {y} {r}">{susp}'
                f'<joint name="{name}_steer_{w}" type="hinge" axis="0 0 1" range="-0.75 0.75" damping="20"/>'
                f'<inertial pos="0 0 0" mass="{p.knuckle_mass}" diaginertia="0.1 0.1 0.1"/>'
                f'{wheel}</body>')
        else:
            wheels.append(wheel.replace('pos="0 0 0">', f'pos="{x} {y} {r}">', 1))
    cabin_len = 0.55 * p.length
    return (
        f'<body name="{name}" pos="{pos[0]} {pos[1]} {pos[2]}">'
        f'<freejoint name="{name}_root"/>'
        f'<inertial pos="{cg[0]} {cg[1]} {cg[2]}" mass="{p.chassis_mass}" '
        f'diaginertia="{p.roll_inertia} {p.pitch_inertia} {p.yaw_inertia}"/>'
        f'<geom name="{name}_body" type="box" pos="{cx} 0 {(body_z0 + body_z1) / 2}" '
        f'size="{p.length / 2} {p.width / 2} {(body_z1 - body_z0) / 2}" {col} mass="0" material="ego_paint"/>'
        f'<geom name="{name}_cabin" type="box" pos="{cx - 0.1 * p.length} 0 {(body_z1 + cabin_z1) / 2}" '
        f'size="{cabin_len / 2} {p.width / 2 - 0.08} {(cabin_z1 - body_z1) / 2}" {col} mass="0" '
        f'material="glass"/>'
        f'{"".join(wheels)}{extra}</body>')


def car_actuators_xml(p: VehicleParams, name: str = "ego") -> str:
    """Steering servos, wheel motors and wheel brakes."""
    parts = []
    for w in ("fl", "fr"):
        parts.append(f'<position name="{name}_steer_{w}" joint="{name}_steer_{w}" kp="{p.steer_kp}" '
                     f'kv="{p.steer_kv}" ctrlrange="-0.75 0.75" ctrllimited="true"/>')
    for w in WHEELS:
        parts.append(f'<motor name="{name}_drive_{w}" joint="{name}_spin_{w}" gear="1" ctrllimited="false"/>')
    for w in WHEELS:
        # force = kv * (ctrl - qvel) with ctrl = 0: gain and force range are set per step.
        parts.append(f'<general name="{name}_brake_{w}" joint="{name}_spin_{w}" gainprm="0" '
                     f'biastype="affine" biasprm="0 0 0" '
                     f'forcelimited="true" forcerange="-1 1"/>')
    return "".join(parts)


def car_contact_xml(name: str = "ego") -> str:
    """Exclusions between the chassis and its wheel bodies (belt and braces over the bit masks)."""
    parts = []
    for w in WHEELS:
        parts.append(f'<exclude body1="{name}" body2="{name}_wheel_{w}"/>')
        if w[0] == "f":
            parts.append(f'<exclude body1="{name}" body2="{name}_knuckle_{w}"/>')
    return "".join(parts)


class Car:
    """Binds a car in a compiled model: applies actuations, reads the state.

    Steering requests pass a rate limiter (max_steer_rate) then Ackermann geometry; an
    acceleration request becomes feed-forward wheel torques: m_eff * a plus the drag and
    rolling resistance the car is known to feel, split over four wheels when driving
    (capped by max_power / v), or brake torques split front/rear when braking.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, params: VehicleParams, name: str = "ego"):
        self.m, self.d, self.p, self.name = model, data, params, name
        self.body_id = model.body(name).id
        jid = model.joint(f"{name}_root").id
        self.qpos_adr = int(model.jnt_qposadr[jid])
        self.qvel_adr = int(model.jnt_dofadr[jid])
        self.steer_qpos = [int(model.jnt_qposadr[model.joint(f"{name}_steer_{w}").id]) for w in ("fl", "fr")]
        self.steer_qvel = [int(model.jnt_dofadr[model.joint(f"{name}_steer_{w}").id]) for w in ("fl", "fr")]
        self.spin_qpos = [int(model.jnt_qposadr[model.joint(f"{name}_spin_{w}").id]) for w in WHEELS]
        self.spin_qvel = [int(model.jnt_dofadr[model.joint(f"{name}_spin_{w}").id]) for w in WHEELS]
        self.act_steer = [model.actuator(f"{name}_steer_{w}").id for w in ("fl", "fr")]
        self.act_drive = np.array([model.actuator(f"{name}_drive_{w}").id for w in WHEELS])
        self.act_brake = np.array([model.actuator(f"{name}_brake_{w}").id for w in WHEELS])
        self._qpos, self._qvel = data.qpos, data.qvel  # views into MjData (valid while it lives)
        self._xfrc = data.xfrc_applied[self.body_id]
        # Per-step reads go through fixed views and one tolist() each (Python floats, the
        # same values as float(v[i])): the root position, quaternion, linear and angular velocity.
        a, v = self.qpos_adr, self.qvel_adr
        self._pos_view, self._quat_view = data.qpos[a:a + 2], data.qpos[a + 3:a + 7]
        self._vel_view, self._omega_view = data.qvel[v:v + 2], data.qvel[v + 3:v + 6]
        self._ctrl = data.ctrl
        # Per-step constants, computed once by the same expressions (so the same bits) as the
        # per-step code used to: `resistance` and `ackermann` evaluate these prefixes first.
        p = params
        self._max_steer = p.max_steer
        self._max_drive, self._max_brake = p.max_drive_accel, p.max_brake_decel
        self._eff_mass = p.effective_mass
        self._radius = p.wheel_radius
        self._max_power = p.max_power
        self._front_share, self._rear_share = p.brake_front_share, 1 - p.brake_front_share
        self._roll_k = p.rolling_coeff * p.mass * GRAVITY          # (rolling_coeff * mass) * g
        self._drag_k = 0.5 * p.air_density * p.drag_area           # (0.5 * rho) * Cd A
        self._wheelbase, self._half_track = p.wheelbase, p.track / 2
        self._ids_steer = (int(self.act_steer[0]), int(self.act_steer[1]))
        self._ids_drive = tuple(int(i) for i in self.act_drive)
        self._dt_consts: tuple[float, float, float] = (math.nan, 0.0, 0.0)  # (dt, steer step, filter alpha)
        self.steer_cmd = 0.0       # rate-limited bicycle angle, rad
        self.ax_filtered = 0.0     # m/s^2
        self._prev_v = (0.0, 0.0)
        self.last_drive_torque = (0.0, 0.0, 0.0, 0.0)  # N m per wheel fl, fr, rl, rr
        self.last_brake_torque = (0.0, 0.0, 0.0, 0.0)

    # --- state ----------------------------------------------------------------------
    # Scalar reads through cached array views (one tolist() per view): these run several
    # times per 2 ms step. The formulas and their evaluation order are the physics': keep them.
    def pose(self) -> tuple[float, float, float]:
        """Rear-axle x, y (m) and yaw (rad) in the world frame."""
        px, py = self._pos_view.tolist()
        return px, py, _yaw(*self._quat_view.tolist())

    def velocity_world(self) -> np.ndarray:
        """(2,) planar velocity of the rear-axle centre, m/s, world frame."""
        return self._vel_view.copy()

    def yaw_rate(self) -> float:
        """rad/s about the world z axis (the free joint's angular velocity is in the body
        frame: world z = third row of the body rotation times it)."""
        return _world_yaw_rate(*self._quat_view.tolist(), *self._omega_view.tolist())

    def steering(self) -> float:
        q = self._qpos
        return bicycle_angle(float(q[self.steer_qpos[0]]), float(q[self.steer_qpos[1]]), self.p)

    def wheel_speeds(self) -> np.ndarray:
        """(4,) wheel spin rates fl, fr, rl, rr, rad/s."""
        return np.array([self._qvel[i] for i in self.spin_qvel])

    def state(self) -> VehicleState:
        # pose(), yaw_rate() and the body-frame velocity from one read of each view.
        quat = self._quat_view.tolist()
        yaw = _yaw(*quat)
        px, py = self._pos_view.tolist()
        vx_w, vy_w = self._vel_view.tolist()
        yaw_rate = _world_yaw_rate(*quat, *self._omega_view.tolist())
        c, s = math.cos(yaw), math.sin(yaw)
        return VehicleState(px, py, yaw, c * vx_w + s * vy_w, -s * vx_w + c * vy_w, yaw_rate,
                            float(self.ax_filtered), self.steering(), float(self.d.time))

    # --- reset ----------------------------------------------------------------------
    def place(self, state: VehicleState) -> None:
        """Put the car at a state: pose, body velocity, yaw rate, steering, rolling wheels."""
        a, v = self.qpos_adr, self.qvel_adr
        self.d.qpos[a:a + 3] = (state.x, state.y, 0.0)  # tyres touching; they settle 0.2 mm
        self.d.qpos[a + 3:a + 7] = (math.cos(state.yaw / 2), 0.0, 0.0, math.sin(state.yaw / 2))
        self.d.qvel[v:v + 6] = 0.0
        vw = state.velocity_world
        self.d.qvel[v:v + 2] = vw
        self.d.qvel[v + 5] = state.yaw_rate  # body z == world z on flat ground
        left, right = ackermann(state.steering, self.p)
        for i, ang in zip(self.steer_qpos, (left, right), strict=True):
            self.d.qpos[i] = ang
        for i in self.steer_qvel:
            self.d.qvel[i] = 0.0
        for i in self.spin_qvel:
            self.d.qvel[i] = state.vx / self.p.wheel_radius
        self.steer_cmd = float(np.clip(state.steering, -self.p.max_steer, self.p.max_steer))
        self.ax_filtered = state.ax
        self._prev_v = (float(vw[0]), float(vw[1]))
        self.m.actuator_gainprm[self.act_brake, 0] = 0.0
        self.m.actuator_biasprm[self.act_brake, 2] = 0.0
        self.m.actuator_forcerange[self.act_brake] = 0.0
        self.last_brake_torque = (0.0, 0.0, 0.0, 0.0)
        self.last_drive_torque = (0.0, 0.0, 0.0, 0.0)
        self.d.ctrl[:] = 0.0
        for i, ang in zip(self.act_steer, (left, right), strict=True):
            self.d.ctrl[i] = ang

    # --- actuation ------------------------------------------------------------------
    def _constants_for(self, dt: float) -> tuple[float, float, float]:
        """(dt, steering step per physics step rad, ax filter gain), cached for the last dt."""
        if dt != self._dt_consts[0]:
            self._dt_consts = (dt, self.p.max_steer_rate * dt, dt / (0.05 + dt))
        return self._dt_consts

    def apply(self, actuation: Actuation, dt: float) -> None:
        """Turn a request into actuator commands for the next physics step of dt s.
        Scalar math on purpose: this runs every 2 ms step (the car's constants are read
        from attributes set when it was bound, not from its params)."""
        step = self._constants_for(dt)[1]
        # Clamps as conditionals: min(max(x, lo), hi) returns the same (NaN and -0.0 included).
        ms = self._max_steer
        req = float(actuation.steering)
        req = -ms if req < -ms else (ms if req > ms else req)
        delta = req - self.steer_cmd
        self.steer_cmd += -step if delta < -step else (step if delta > step else delta)
        ctrl = self._ctrl
        i_left, i_right = self._ids_steer
        ctrl[i_left], ctrl[i_right] = _ackermann(math.tan(self.steer_cmd), self._wheelbase, self._half_track)

        accel = float(actuation.acceleration)
        lo, hi = -self._max_brake, self._max_drive
        accel = lo if accel < lo else (hi if accel > hi else accel)
        yaw = _yaw(*self._quat_view.tolist())
        c, s = math.cos(yaw), math.sin(yaw)
        vx, vy = self._vel_view.tolist()
        v_long = c * vx + s * vy
        resist = self.resistance(v_long)
        # Drag and rolling resistance act on the chassis as an external force (the plane has none).
        xfrc = self._xfrc
        xfrc[0] = -resist * c
        xfrc[1] = -resist * s
        force = self._eff_mass * accel + resist  # N at the contact patches, forward +
        r = self._radius
        if force >= 0.0:
            force = min(force, self._max_power / max(abs(v_long), 1.0))
            tq = force * r / 4
            drive = (tq, tq, tq, tq)
            brake = _NO_TORQUE
        else:
            total = -force * r
            front = self._front_share * total / 2
            rear = self._rear_share * total / 2
            drive = _NO_TORQUE
            brake = (front, front, rear, rear)
        i0, i1, i2, i3 = self._ids_drive
        ctrl[i0], ctrl[i1], ctrl[i2], ctrl[i3] = drive
        if brake != self.last_brake_torque:  # model writes only when the brake changes
            kv = self.p.brake_kv if brake[0] > 0.0 else 0.0
            for i, tq in zip(self.act_brake, brake, strict=True):
                self.m.actuator_gainprm[i, 0] = kv
                self.m.actuator_biasprm[i, 2] = -kv
                self.m.actuator_forcerange[i, 0] = -tq
                self.m.actuator_forcerange[i, 1] = tq
        self.last_drive_torque, self.last_brake_torque = drive, brake

    def resistance(self, v_long: float) -> float:
        """Aerodynamic drag plus rolling resistance, N, opposing the motion (smooth at 0)."""
        # _roll_k = (rolling_coeff * mass) * g and _drag_k = (0.5 * rho) * Cd A: the products
        # in the order the formula evaluates them
        return self._roll_k * math.tanh(v_long / 0.5) + self._drag_k * v_long * abs(v_long)

    def after_step(self, dt: float, velocity: tuple[float, float] | None = None) -> None:
        """Update the filtered longitudinal acceleration (time constant 50 ms). velocity:
        the world (vx, vy) m/s after the step, if the caller has read it."""
        alpha = self._constants_for(dt)[2]
        vx, vy = self._vel_view.tolist() if velocity is None else velocity
        prev_x, prev_y = self._prev_v
        ax_w, ay_w = (vx - prev_x) / dt, (vy - prev_y) / dt
        self._prev_v = (vx, vy)
        yaw = _yaw(*self._quat_view.tolist())
        a_long = math.cos(yaw) * ax_w + math.sin(yaw) * ay_w
        self.ax_filtered += alpha * (a_long - self.ax_filtered)
