"""What the LTV-MPC and the IPOPT NMPC share: the horizon reference and the cost terms.

Both solve the same problem (same model, horizon, costs and limits):
    min  sum_{k=1..N} w_k [ w_lat e_lat^2 + w_lon e_lon^2 + w_yaw (yaw - yaw_r)^2 + w_v (v - v_r)^2 ]
       + sum_{k=0..N-1} [ w_steer (d_k - d_ff,k)^2 + w_accel a_k^2
                          + w_steer_rate ((d_k - d_{k-1}) / h)^2 + w_jerk ((a_k - a_{k-1}) / h)^2 ]
    s.t. z_{k+1} = F(z_k, u_k),  |d_k| <= d_max,  -a_brake <= a_k <= a_max,
         |d_k - d_{k-1}| <= rate_max h_k,  |a_k - a_{k-1}| <= jerk_max h_k
with e_lat / e_lon the position error across / along the reference heading, w_k = 1
except the terminal multiplier at k = N, u_{-1} the command applied last, h_0 the
control period (the first command follows the last one after dt) and h_k = h after.
d_ff is the steering that holds the reference curvature (identified wheelbase and
understeer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.config import MPCConfig
from controllers.timed_path import TimedPath


@dataclass
class HorizonReference:
    """Reference at the N stage times t_now + k h, k = 1..N."""

    xy: np.ndarray         # (N, 2) m
    yaw: np.ndarray        # (N,) rad, unwrapped near the car's heading
    v: np.ndarray          # (N,) m/s
    delta_ff: np.ndarray   # (N,) rad, steering feedforward for stage k-1's input


def horizon_reference(path: TimedPath, t_now: float, config: MPCConfig, car_yaw: float) -> HorizonReference:
    n, h = config.horizon_steps, config.step_s
    times = t_now + h * np.arange(0, n + 1)                  # stage starts 0..N
    xy_all, yaw_all, v_all, kappa_all = path.sample(times)
    xy, yaw, v = xy_all[1:], yaw_all[1:], v_all[1:]
    yaw = yaw + 2 * math.pi * round((car_yaw - yaw[0]) / (2 * math.pi))
    veh = config.vehicle
    # the input u_k acts during stage k..k+1: feed it the curvature at the start of that stage
    v0, kappa0 = v_all[:-1], kappa_all[:-1]
    delta_ff = np.arctan((veh.wheelbase_m + veh.understeer_s2pm * v0 ** 2) * kappa0)
    delta_ff = np.minimum(np.maximum(delta_ff, -veh.max_steer_rad), veh.max_steer_rad)
    return HorizonReference(xy=xy, yaw=yaw, v=v, delta_ff=delta_ff)


def input_bounds(config: MPCConfig) -> tuple[np.ndarray, np.ndarray]:
    veh = config.vehicle
    return (np.array([-veh.max_steer_rad, -veh.max_decel_mps2]),
            np.array([veh.max_steer_rad, veh.max_accel_mps2]))


def rate_bounds(config: MPCConfig) -> np.ndarray:
    """Largest |u_k - u_{k-1}| per second: (steering rate, jerk)."""
    veh = config.vehicle
    return np.array([veh.max_steer_rate_radps, veh.max_jerk_mps3])


def stage_weights(config: MPCConfig) -> np.ndarray:
    """(N,) multipliers of the tracking weights (terminal weight at the last stage)."""
    w = np.ones(config.horizon_steps)
    w[-1] = config.weights.terminal
    return w


def shift_inputs(U_prev: np.ndarray, t_prev: float, t_now: float, h: float) -> np.ndarray:
    """The previous plan of inputs (nu, N), made at t_prev, resampled at t_now + k h (held at its end)."""
    n = U_prev.shape[1]
    f = np.minimum(np.maximum((t_now - t_prev) / h + np.arange(n), 0.0), n - 1.0)
    i = np.minimum(f.astype(np.int64), max(n - 2, 0))
    w = f - i
    return U_prev[:, i] * (1.0 - w) + U_prev[:, np.minimum(i + 1, n - 1)] * w
