"""What every shipped tracker shares: reference handling, limits, and the fallback.

A tracker must never raise into the simulation loop. `TrackerBase.step` validates the
reference (an invalid one is reported and answered with the fallback), rebuilds the
dense `TimedPath` only when a new reference arrives, calls the subclass's `_control`,
and turns any failure there (or a non-finite answer) into the fallback action:
hold the steering (or, for the MPC, the previous solution's next input) and brake.
"""

from __future__ import annotations

import math
import time
import traceback
from typing import Any

import numpy as np

from controllers.config import VehicleParams
from controllers.interface import (
    Actuation,
    InvalidReference,
    PredictedObstacle,
    Reference,
    TrackerStepInfo,
    VehicleState,
)
from controllers.timed_path import TimedPath

FALLBACK_DECEL_MPS2 = 4.0   # firm but not an emergency stop


class TrackerBase:
    name = "base"

    def __init__(self, config: Any) -> None:
        self.config = config
        self.vehicle: VehicleParams = config.vehicle
        self.dt: float = float(config.dt)
        self._info = TrackerStepInfo()
        self._path: TimedPath | None = None
        self._path_key: bytes | None = None
        self._path_ref: Reference | None = None
        self._last = Actuation(0.0, 0.0)
        self._fallback_steps = 0

    # -- protocol ---------------------------------------------------------------------
    @property
    def last_info(self) -> TrackerStepInfo:
        return self._info

    def reset(self, state: VehicleState) -> None:
        self._path = None
        self._path_key = None
        self._path_ref = None
        self._last = Actuation(float(state.steering), 0.0)
        self._fallback_steps = 0
        self._info = TrackerStepInfo()
        self._reset(state)

    def step(self, state: VehicleState, reference: Reference,
             obstacles: list[PredictedObstacle] | None = None) -> Actuation:
        start = time.perf_counter()
        if not state.is_finite():
            return self._fallback(state, "fallback: non-finite vehicle state", start)
        try:
            path = self._path_for(reference, state)
        except InvalidReference as exc:
            return self._fallback(state, f"fallback: invalid reference: {exc}", start)
        try:
            actuation, info = self._control(state, path, obstacles)
        except Exception as exc:  # noqa: BLE001 - the loop must keep running; the status says why
            detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
            return self._fallback(state, f"fallback: controller error: {detail}", start)
        if info.status != "ok" or not (math.isfinite(actuation.steering)
                                       and math.isfinite(actuation.acceleration)):
            status = info.status if info.status != "ok" else "fallback: non-finite actuation"
            return self._fallback(state, status, start, info)
        actuation = self._clamp(actuation)
        self._fallback_steps = 0
        self._last = actuation
        info.solve_ms = info.solve_ms or (time.perf_counter() - start) * 1e3
        self._info = info
        return actuation

    # -- for subclasses ---------------------------------------------------------------
    def _reset(self, state: VehicleState) -> None:
        pass

    def _control(self, state: VehicleState, path: TimedPath,
                 obstacles: list[PredictedObstacle] | None) -> tuple[Actuation, TrackerStepInfo]:
        raise NotImplementedError

    def _fallback_action(self, state: VehicleState) -> Actuation:
        """Hold the steering, brake (the MPC overrides the first step with its plan)."""
        accel = -FALLBACK_DECEL_MPS2 if state.vx > 0.05 else 0.0
        return Actuation(self._last.steering, accel)

    # -- helpers ----------------------------------------------------------------------
    def _path_for(self, reference: Reference, state: VehicleState) -> TimedPath:
        # a new plan arrives every 0.5 s; the dense path is rebuilt only then
        if self._path is not None and reference is self._path_ref:
            return self._path            # the loop hands the same plan object until the next one
        key = _content_key(reference)
        if self._path is None or key != self._path_key:
            self._path = None
            path = TimedPath(reference, fallback_yaw=state.yaw)
            self._path, self._path_key = path, key
        self._path_ref = reference
        return self._path

    def _fallback(self, state: VehicleState, status: str, start: float,
                  info: TrackerStepInfo | None = None) -> Actuation:
        try:
            actuation = self._clamp(self._fallback_action(state))
        except Exception:  # noqa: BLE001 - last resort: straight and brake
            actuation = Actuation(0.0, -FALLBACK_DECEL_MPS2)
        self._fallback_steps += 1
        self._last = actuation
        info = info or TrackerStepInfo()
        info.status = status if status.startswith("fallback") else f"fallback: {status}"
        info.solve_ms = (time.perf_counter() - start) * 1e3
        info.extra["fallback_steps"] = self._fallback_steps
        self._info = info
        return actuation

    def _clamp(self, a: Actuation) -> Actuation:
        veh = self.vehicle
        steer = min(veh.max_steer_rad, max(-veh.max_steer_rad, float(a.steering)))
        accel = min(veh.max_accel_mps2, max(-veh.max_decel_mps2, float(a.acceleration)))
        return Actuation(steer, accel)


def _content_key(reference: Reference) -> bytes:
    """Identifies a reference by its values (a loop may rebuild the same plan's object every step)."""
    parts = [np.ascontiguousarray(reference.t, dtype=float).tobytes(), b"|",
             np.ascontiguousarray(reference.xy, dtype=float).tobytes(), b"|"]
    if reference.v is not None:
        parts.append(np.ascontiguousarray(reference.v, dtype=float).tobytes())
    parts.append(str(reference.max_jump_m).encode())
    return b"".join(parts)

