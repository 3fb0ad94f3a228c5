"""Identify the trackers' vehicle parameters on a plant (the MuJoCo car) by experiment.

Short open-loop experiments through the `Plant` protocol only (no knowledge of how the
plant is built), each fitted by least squares:
1. steering steps: a large step gives the steering rate limit and the angle limit, a
   small step the first-order lag time constant (rate-limited lag model, grid search);
2. acceleration steps (drive and brake) from cruising speed: lag time constant and gain
   of the acceleration response (fitted on the speed trace), and the decelerations the
   car actually reaches for a full-brake and a full-drive request;
3. steady-state cornering at several speeds: effective wheelbase L and understeer
   gradient K from yaw_rate = v tan(delta) / (L + K v^2) (linear least squares in v^2),
   and, with the known mass, yaw inertia and centre-of-gravity position (the car's data
   sheet, passed in), the front and rear cornering stiffnesses from the steady-state axle
   forces and slip angles.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.config import VehicleParams
from controllers.interface import Actuation, Plant, VehicleState

SAMPLE_S = 0.01
JERK_LIMIT_MPS3 = 20.0          # a design limit (comfort), not a property of the car
DECEL_MARGIN = 0.9              # the MPC plans with 90 % of the measured full braking


@dataclass(frozen=True)
class KnownData:
    """Data-sheet values the experiments cannot separate: kg, kg m^2, m (CG ahead of the front axle)."""

    mass_kg: float = 1500.0
    yaw_inertia_kgm2: float = 2600.0
    cg_to_front_m: float = 1.15


def _run(plant: Plant, start: VehicleState, duration: float, command) -> dict[str, np.ndarray]:
    """Drive `command(t, state) -> Actuation` for `duration` s; samples every SAMPLE_S."""
    state = plant.reset(start)
    t0 = state.t
    rec: dict[str, list[float]] = {k: [] for k in ("t", "steer", "vx", "vy", "r", "ax", "x", "y", "yaw")}
    for _ in range(int(round(duration / SAMPLE_S))):
        act = command(state.t - t0, state)
        state = plant.step(act, SAMPLE_S)
        rec["t"].append(state.t - t0)
        rec["steer"].append(state.steering)
        rec["vx"].append(state.vx)
        rec["vy"].append(state.vy)
        rec["r"].append(state.yaw_rate)
        rec["ax"].append(state.ax)
        rec["x"].append(state.x)
        rec["y"].append(state.y)
        rec["yaw"].append(state.yaw)
    return {k: np.asarray(v) for k, v in rec.items()}


def _hold_speed(v_target: float, gain: float = 2.0):
    return lambda state: gain * (v_target - state.vx)


def _lag_response(cmd: float, start: float, rate_limit: float, taus: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Rate-limited first-order lag responses (len(taus), len(t)) to a step to `cmd`."""
    out = np.empty((len(taus), len(t)))
    dt = 1e-3
    n = int(round(t[-1] / dt)) + 1
    grid = np.arange(1, n + 1) * dt
    for i, tau in enumerate(taus):
        y = start
        ys = np.empty(n)
        for k in range(n):
            rate = (cmd - y) / max(tau, dt)
            rate = max(-rate_limit, min(rate_limit, rate))
            y += rate * dt
            ys[k] = y
        out[i] = np.interp(t, grid, ys)
    return out


def identify_steering(plant: Plant, origin: tuple[float, float, float]) -> dict[str, float]:
    x0, y0, yaw0 = origin
    big = _run(plant, VehicleState(x0, y0, yaw0, 3.0), 1.5,
               lambda t, s: Actuation(1.0 if t >= 0.1 else 0.0, _hold_speed(3.0)(s)))
    rate = np.diff(big["steer"]) / SAMPLE_S
    max_rate = float(np.percentile(np.abs(rate), 99))
    max_steer = float(np.max(big["steer"]))
    step = 0.04
    small = _run(plant, VehicleState(x0, y0, yaw0, 8.0), 0.6,
                 lambda t, s: Actuation(step if t >= 0.1 else 0.0, _hold_speed(8.0)(s)))
    mask = small["t"] >= 0.1
    t = small["t"][mask] - 0.1 + SAMPLE_S
    y = small["steer"][mask]
    taus = np.arange(0.0, 0.3, 0.005)
    sims = _lag_response(step, float(small["steer"][~mask][-1]) if np.any(~mask) else 0.0, max_rate, taus, t)
    sse = np.sum((sims - y[None, :]) ** 2, axis=1)
    tau = float(taus[int(np.argmin(sse))])
    rms = float(math.sqrt(sse.min() / len(t)))
    return {"max_steer_rad": max_steer, "max_steer_rate_radps": max_rate, "steer_tau_s": tau,
            "steer_fit_rms_rad": rms}


def _fit_accel_lag(records: list[tuple[np.ndarray, np.ndarray, float, float]]) -> tuple[float, float, float]:
    """Grid search of (tau, gain) of v' = a, a' = (gain a_cmd - a) / tau on speed traces."""
    taus = np.arange(0.0, 0.6, 0.005)
    gains = np.arange(0.7, 1.3, 0.005)
    best = (math.inf, 0.0, 1.0)
    for tau in taus:
        for_gain = []
        for t, v, v0, a_cmd in records:
            # speed response of a first-order lag to a step at t = 0 from a = 0
            if tau <= 1e-6:
                shape = t
            else:
                shape = t - tau * (1 - np.exp(-t / tau))
            for_gain.append((shape * a_cmd, v - v0))
        errs = np.array([sum(float(np.sum((g * s - dv) ** 2)) for s, dv in for_gain) for g in gains])
        j = int(np.argmin(errs))
        if errs[j] < best[0]:
            best = (float(errs[j]), float(tau), float(gains[j]))
    n = sum(len(r[0]) for r in records)
    return best[1], best[2], math.sqrt(best[0] / n)


def identify_acceleration(plant: Plant, origin: tuple[float, float, float]) -> dict[str, float]:
    x0, y0, yaw0 = origin
    records = []
    for v0, a_cmd in ((10.0, 1.5), (15.0, -3.0)):
        rec = _run(plant, VehicleState(x0, y0, yaw0, v0), 1.6,
                   lambda t, s, a_cmd=a_cmd: Actuation(0.0, a_cmd if t >= 0.1 else 0.0))
        mask = rec["t"] > 0.1
        t = rec["t"][mask] - 0.1
        v_start = float(np.interp(0.1, rec["t"], rec["vx"]))
        records.append((t, rec["vx"][mask], v_start, a_cmd))
    tau, gain, rms = _fit_accel_lag(records)

    def plateau(v0: float, a_cmd: float) -> float:
        rec = _run(plant, VehicleState(x0, y0, yaw0, v0), 1.0, lambda t, s: Actuation(0.0, a_cmd))
        late = rec["t"] > 0.4
        return float(np.polyfit(rec["t"][late], rec["vx"][late], 1)[0])

    decel = -plateau(20.0, -30.0)
    accel = plateau(8.0, 30.0)
    return {"accel_tau_s": tau, "accel_gain": gain, "accel_fit_rms_mps": rms,
            "measured_full_brake_mps2": decel, "measured_full_drive_mps2_at_8mps": accel}


def identify_cornering(plant: Plant, origin: tuple[float, float, float], known: KnownData,
                       nominal_wheelbase: float, speeds: tuple[float, ...] = (6.0, 10.0, 14.0, 18.0),
                       lateral_accel: float = 2.5) -> dict[str, Any]:
    x0, y0, yaw0 = origin
    rows = []
    for v in speeds:
        delta = math.atan(nominal_wheelbase * lateral_accel / v ** 2)
        start = VehicleState(x0, y0, yaw0, v, yaw_rate=v * math.tan(delta) / nominal_wheelbase,
                             steering=delta)
        rec = _run(plant, start, 2.5, lambda t, s, v=v, delta=delta: Actuation(delta, _hold_speed(v)(s)))
        late = rec["t"] > 1.5
        vx, vy, r = (float(np.mean(rec[k][late])) for k in ("vx", "vy", "r"))
        d = float(np.mean(rec["steer"][late]))
        rows.append({"v": vx, "vy": vy, "r": r, "delta": d})
    v = np.array([row["v"] for row in rows])
    l_eff = np.array([row["v"] * math.tan(row["delta"]) / row["r"] for row in rows])
    X = np.stack([np.ones_like(v), v ** 2], axis=1)
    (wheelbase, understeer), *_ = np.linalg.lstsq(X, l_eff, rcond=None)
    fit_rms = float(np.sqrt(np.mean((X @ np.array([wheelbase, understeer]) - l_eff) ** 2)))
    # cornering stiffness from steady-state axle forces and slips (small angles)
    L = float(wheelbase)
    lf = known.cg_to_front_m
    lr = L - lf
    cfs, crs = [], []
    for row in rows:
        ay = row["v"] * row["r"]
        fyf = known.mass_kg * ay * lr / L
        fyr = known.mass_kg * ay * lf / L
        alpha_f = row["delta"] - (row["vy"] + L * row["r"]) / row["v"]
        alpha_r = -row["vy"] / row["v"]
        if abs(alpha_f) > 1e-4:
            cfs.append(fyf / alpha_f)
        if abs(alpha_r) > 1e-4:
            crs.append(fyr / alpha_r)
    return {"wheelbase_m": float(wheelbase), "understeer_s2pm": float(understeer),
            "wheelbase_fit_rms_m": fit_rms,
            "cornering_front_npr": float(np.median(cfs)) if cfs else None,
            "cornering_rear_npr": float(np.median(crs)) if crs else None,
            "cornering_points": rows}


def identify_vehicle(plant: Plant, known: KnownData | None = None,
                     origin: tuple[float, float, float] = (-80.0, 0.0, 0.0),
                     nominal_wheelbase: float = 2.7, source: str = "plant") -> VehicleParams:
    """Run all experiments on `plant` and return VehicleParams with their provenance."""
    known = known or KnownData()
    steer = identify_steering(plant, origin)
    accel = identify_acceleration(plant, origin)
    corner = identify_cornering(plant, origin, known, nominal_wheelbase)
    cf = corner["cornering_front_npr"] or 80000.0
    cr = corner["cornering_rear_npr"] or 80000.0
    params = VehicleParams(
        wheelbase_m=corner["wheelbase_m"], understeer_s2pm=max(-0.05, min(0.5, corner["understeer_s2pm"])),
        steer_tau_s=steer["steer_tau_s"], accel_tau_s=accel["accel_tau_s"], accel_gain=accel["accel_gain"],
        max_steer_rad=steer["max_steer_rad"], max_steer_rate_radps=steer["max_steer_rate_radps"],
        max_accel_mps2=min(4.0, accel["measured_full_drive_mps2_at_8mps"]),
        max_decel_mps2=DECEL_MARGIN * accel["measured_full_brake_mps2"], max_jerk_mps3=JERK_LIMIT_MPS3,
        mass_kg=known.mass_kg, yaw_inertia_kgm2=known.yaw_inertia_kgm2, cg_to_front_m=known.cg_to_front_m,
        cornering_front_npr=float(np.clip(cf, 1001.0, 2e6)),
        cornering_rear_npr=float(np.clip(cr, 1001.0, 2e6)),
        provenance={
            "method": "controllers.identification.identify_vehicle: steering steps (rate limit, "
                      "angle limit, lag), acceleration steps (lag, gain, full-brake and full-drive "
                      "plateaus), steady-state cornering at 6/10/14/18 m/s (L + K v^2 fit, cornering "
                      "stiffness from axle forces); mass, yaw inertia and CG position from the car's data "
                      f"sheet; jerk limit a design choice; max_decel = {DECEL_MARGIN} x measured full "
                      "braking",
            "command": "bridgead tune --identify --out controllers/configs/vehicle.yaml",
            "source": source,
            "date": datetime.date.today().isoformat(),
            "fit": {"steer_fit_rms_rad": steer["steer_fit_rms_rad"],
                    "accel_fit_rms_mps": accel["accel_fit_rms_mps"],
                    "wheelbase_fit_rms_m": corner["wheelbase_fit_rms_m"],
                    "measured_full_brake_mps2": accel["measured_full_brake_mps2"],
                    "measured_full_drive_mps2_at_8mps": accel["measured_full_drive_mps2_at_8mps"],
                    "cornering_points": corner["cornering_points"]},
        })
    return params
