"""What every trajectory tracker sees and returns (DESIGN.md, "Observation -> plan -> control").

`controllers` never imports `worlds`: anything with `reset(state)` / `step(actuation, dt)`
(the `Plant` protocol) can be driven, the physical MuJoCo car included.

Frames: world frame x east, y north; the vehicle pose is the rear-axle centre on the
ground; yaw counter-clockwise from x. SI units throughout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np


class InvalidReference(ValueError):
    """A reference trajectory that must not be tracked (NaN, too short, bad times, jumps)."""



def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Angle(s) wrapped to [-pi, pi), rad: the yaw convention of the states here (shared
    with worlds, which may import this contract); a Python float stays one."""
    if isinstance(a, float | int):
        return (a + math.pi) % (2.0 * math.pi) - math.pi
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi

@dataclass(frozen=True)
class VehicleState:
    """State of a car, pose at the rear-axle centre.

    x, y: world position, m. yaw: heading, rad. vx, vy: body-frame velocity at the rear
    axle, m/s. yaw_rate: rad/s. ax: longitudinal acceleration, m/s^2. steering: front
    road-wheel angle (bicycle equivalent), rad, left positive. t: simulation time, s.
    """

    x: float
    y: float
    yaw: float
    vx: float
    vy: float = 0.0
    yaw_rate: float = 0.0
    ax: float = 0.0
    steering: float = 0.0
    t: float = 0.0

    @property
    def speed(self) -> float:
        """Magnitude of the planar velocity, m/s."""
        return math.hypot(self.vx, self.vy)

    @property
    def velocity_world(self) -> np.ndarray:
        """Planar velocity in the world frame, shape (2,), m/s."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([c * self.vx - s * self.vy, s * self.vx + c * self.vy])

    def is_finite(self) -> bool:
        # One sum: NaN and infinities propagate through it (called every 2 ms in the loop).
        return math.isfinite(self.x + self.y + self.yaw + self.vx + self.vy + self.yaw_rate
                             + self.ax + self.steering + self.t)


@dataclass(frozen=True)
class Actuation:
    """What a tracker asks of the car.

    steering: requested front road-wheel angle, rad, left positive.
    acceleration: requested longitudinal acceleration, m/s^2, negative = braking.
    """

    steering: float
    acceleration: float


@dataclass(frozen=True)
class Reference:
    """A timed world-frame trajectory to follow.

    t: (N,) absolute simulation times, s, strictly increasing. xy: (N, 2) world
    positions of the rear-axle centre, m. v: (N,) speeds, m/s, or None to derive them
    from the spacing of the points.
    """

    t: np.ndarray
    xy: np.ndarray
    v: np.ndarray | None = None

    max_jump_m: float = 25.0  # consecutive points farther apart than this are a corrupt plan

    def validate(self) -> None:
        """Raise `InvalidReference` naming the problem, or return silently."""
        t = np.asarray(self.t, dtype=float)
        xy = np.asarray(self.xy, dtype=float)
        if t.ndim != 1 or xy.ndim != 2 or xy.shape[1] != 2 or xy.shape[0] != t.shape[0]:
            raise InvalidReference(f"reference shapes t{t.shape} xy{xy.shape}: need t (N,), xy (N, 2)")
        if t.shape[0] < 2:
            raise InvalidReference(f"reference has {t.shape[0]} point(s): need at least 2")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(xy))):
            raise InvalidReference("reference contains NaN or infinite values")
        if self.v is not None:
            v = np.asarray(self.v, dtype=float)
            if v.shape != t.shape or not np.all(np.isfinite(v)):
                raise InvalidReference("reference speeds must be finite with shape (N,)")
        if np.any(np.diff(t) <= 0):
            i = int(np.argmax(np.diff(t) <= 0))
            raise InvalidReference(f"reference times not strictly increasing at index {i + 1}")
        jumps = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        if np.any(jumps > self.max_jump_m):
            i = int(np.argmax(jumps))
            raise InvalidReference(
                f"reference jumps {jumps[i]:.1f} m between points {i} and {i + 1} "
                f"(more than {self.max_jump_m} m)")


@dataclass(frozen=True)
class PredictedObstacle:
    """An obstacle the safety-aware tracker must keep clear of.

    t: (T,) absolute times, s; xy: (T, 2) world centre positions, m; yaw: (T,) rad;
    length, width: m.
    """

    t: np.ndarray
    xy: np.ndarray
    yaw: np.ndarray
    length: float
    width: float


@dataclass
class TrackerStepInfo:
    """Per-step diagnostics for logging: predicted trajectory (K, 2) world xy or None,
    solve time (ms), solver iterations, and a status string (`ok`, `fallback: ...`)."""

    predicted_xy: np.ndarray | None = None
    solve_ms: float = 0.0
    iterations: int = 0
    status: str = "ok"
    extra: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Tracker(Protocol):
    """Turns the latest reference and the vehicle state into an actuation, at its own rate."""

    name: str
    dt: float  # control period, s (0.05 for 20 Hz)

    def reset(self, state: VehicleState) -> None: ...

    def step(self, state: VehicleState, reference: Reference,
             obstacles: list[PredictedObstacle] | None = None) -> Actuation: ...

    @property
    def last_info(self) -> TrackerStepInfo: ...


@runtime_checkable
class Plant(Protocol):
    """Anything that can be driven: the MuJoCo car, or a model for tests."""

    def reset(self, state: VehicleState) -> VehicleState: ...

    def step(self, actuation: Actuation, dt: float) -> VehicleState: ...
