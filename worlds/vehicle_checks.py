"""Physical checks of the ego car (`bridgead vehicle-check`): braking, straight running,
steady-state cornering against the kinematic bicycle, top speed.

Each check drives the real MuJoCo car (worlds.plant.MujocoCarPlant) and returns plain
figures; nothing is assumed about the result.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.interface import Actuation, VehicleState
from worlds.plant import MujocoCarPlant

GRAVITY = 9.81


def braking(plant: MujocoCarPlant, v0: float = 20.0, decel_request: float = 10.0) -> dict:
    """Full braking from v0 m/s to standstill: stopping distance m, mean deceleration m/s^2."""
    st = plant.reset(VehicleState(0.0, 0.0, 0.0, v0))
    x0 = np.array([st.x, st.y])
    t0 = st.t
    dt = plant.dt
    peak = 0.0
    while st.vx > 0.01 and st.t - t0 < 10.0:
        st = plant.step(Actuation(0.0, -decel_request), dt)
        peak = min(peak, st.ax)
    dist = float(np.linalg.norm(np.array([st.x, st.y]) - x0))
    return {"braking_decel_mps2": v0 ** 2 / (2 * dist), "stopping_distance_m": dist,
            "stopping_time_s": st.t - t0, "braking_from_mps": v0, "braking_heading_change_rad": abs(st.yaw)}


def _hold_speed(st: VehicleState, v: float, steer: float = 0.0) -> Actuation:
    return Actuation(steer, float(np.clip(1.5 * (v - st.vx), -5.0, 3.0)))


def straight_line(plant: MujocoCarPlant, v: float = 15.0, distance: float = 100.0) -> dict:
    """Zero steering at v m/s (speed held) over `distance` m: the largest lateral drift, m."""
    st = plant.reset(VehicleState(0.0, 0.0, 0.0, v))
    drift = 0.0
    while st.x < distance:
        st = plant.step(_hold_speed(st, v), 0.01)
        drift = max(drift, abs(st.y))
    return {"straight_drift_m": drift, "straight_speed_mps": v, "straight_distance_m": distance,
            "straight_heading_change_rad": abs(st.yaw)}


def cornering(plant: MujocoCarPlant, speeds=(5.0, 10.0, 15.0, 20.0), radius: float = 60.0,
              settle_s: float = 6.0) -> dict:
    """Steady-state cornering with the kinematic steering angle atan(L / R) for R m held at
    each speed: measured yaw rate against the kinematic bicycle's v tan(delta) / L, path
    radius, lateral acceleration and the understeer gradient (delta - L / R_meas) / a_y."""
    L = plant.params.wheelbase
    delta = math.atan(L / radius)
    rows = []
    for v in speeds:
        st = plant.reset(VehicleState(0.0, 0.0, 0.0, float(v), steering=delta))
        t_end = st.t + settle_s
        samples = []
        while st.t < t_end:
            st = plant.step(_hold_speed(st, float(v), delta), 0.01)
            if st.t > t_end - 1.0:
                samples.append((st.vx, st.yaw_rate, st.vy, st.steering))
        vx, r, vy, steer = np.mean(np.array(samples), axis=0)
        kin = vx * math.tan(steer) / L
        ay = vx * r
        r_meas = vx / r if abs(r) > 1e-6 else math.inf
        gradient = (steer - L / r_meas) / ay if abs(ay) > 1e-6 else 0.0
        rows.append({"speed_mps": float(vx), "steering_rad": float(steer), "yaw_rate_radps": float(r),
                     "kinematic_yaw_rate_radps": float(kin), "yaw_rate_ratio": float(r / kin),
                     "path_radius_m": float(r_meas), "lateral_accel_mps2": float(ay),
                     "sideslip_rad": float(math.atan2(vy, vx)),
                     "understeer_gradient_rad_per_mps2": float(gradient)})
    grads = [row["understeer_gradient_rad_per_mps2"] for row in rows if row["lateral_accel_mps2"] > 0.5]
    mean_grad = float(np.mean(grads)) if grads else 0.0
    behaviour = "understeer" if mean_grad > 5e-4 else "oversteer" if mean_grad < -5e-4 else "neutral"
    return {"cornering": rows, "cornering_radius_m": radius, "understeer_gradient_rad_per_mps2": mean_grad,
            "steering_behaviour": behaviour}


def top_speed(plant: MujocoCarPlant, v_start: float = 30.0, max_time: float = 90.0) -> dict:
    """Full drive request from v_start m/s until the speed stops rising (< 0.02 m/s^2 over 2 s)."""
    st = plant.reset(VehicleState(0.0, 0.0, 0.0, v_start))
    t0 = st.t
    last_v, last_t = st.vx, st.t
    while st.t - t0 < max_time:
        st = plant.step(Actuation(0.0, plant.params.max_drive_accel), 0.05)
        if st.t - last_t >= 2.0:
            if (st.vx - last_v) / (st.t - last_t) < 0.02:
                break
            last_v, last_t = st.vx, st.t
    return {"top_speed_mps": float(st.vx), "top_speed_time_s": float(st.t - t0)}


def run_all(quick: bool = False) -> dict:
    """Every check on a fresh plant, as one flat-ish dict (cornering rows nested)."""
    plant = MujocoCarPlant("straight")
    out: dict = {}
    out.update(braking(plant))
    out.update(straight_line(plant))
    out.update(cornering(plant, speeds=(5.0, 15.0) if quick else (5.0, 10.0, 15.0, 20.0, 25.0)))
    out.update(top_speed(plant, max_time=30.0 if quick else 90.0))
    p = plant.params
    out["vehicle"] = {"mass_kg": p.mass, "length_m": p.length, "width_m": p.width, "wheelbase_m": p.wheelbase,
                      "tyre_friction": p.tyre_friction, "max_power_w": p.max_power}
    return out
