"""A kinematic bicycle with actuator lags: a stand-in plant for unit tests only.

The acceptance figures are measured on the physical MuJoCo car (`worlds.plant`); this
model lets the controllers' own tests run without MuJoCo and with known parameters
(the identification test checks that the routine recovers them).
"""

from __future__ import annotations

import math

from controllers.config import VehicleParams
from controllers.interface import Actuation, VehicleState


class BicyclePlant:
    """Rear-axle kinematic bicycle; steering and acceleration follow their commands as
    first-order lags (time constants from `params`), integrated at `physics_dt`."""

    def __init__(self, params: VehicleParams | None = None, physics_dt: float = 0.002) -> None:
        self.p = params or VehicleParams()
        self.physics_dt = physics_dt
        self.state = VehicleState(0.0, 0.0, 0.0, 0.0)

    def reset(self, state: VehicleState) -> VehicleState:
        self.state = state
        return state

    def step(self, actuation: Actuation, dt: float) -> VehicleState:
        n = max(1, int(round(dt / self.physics_dt)))
        p = self.p
        x, y, yaw, v = self.state.x, self.state.y, self.state.yaw, self.state.vx
        delta, acc, t = self.state.steering, self.state.ax, self.state.t
        steer_cmd = max(-p.max_steer_rad, min(p.max_steer_rad, actuation.steering))
        acc_cmd = max(-p.max_decel_mps2, min(p.max_accel_mps2, actuation.acceleration)) * p.accel_gain
        h = self.physics_dt
        yaw_rate = 0.0
        for _ in range(n):
            rate = (steer_cmd - delta) / max(p.steer_tau_s, h)
            rate = max(-p.max_steer_rate_radps, min(p.max_steer_rate_radps, rate))
            delta += rate * h
            acc += (acc_cmd - acc) * min(1.0, h / max(p.accel_tau_s, h))
            a_eff = acc if v > 0.0 or acc > 0.0 else 0.0
            yaw_rate = v * math.tan(delta) / (p.wheelbase_m + p.understeer_s2pm * v * v)
            x += v * math.cos(yaw) * h
            y += v * math.sin(yaw) * h
            yaw += yaw_rate * h
            v = max(0.0, v + a_eff * h)
            t += h
        self.state = VehicleState(x, y, yaw, v, 0.0, yaw_rate, acc if v > 0 else 0.0, delta, t)
        return self.state
