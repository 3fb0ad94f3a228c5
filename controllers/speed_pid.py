"""Speed loop of the geometric baselines: PID on speed, a station (timed-position) term,
and the reference acceleration as feedforward."""

from __future__ import annotations

import math

import numpy as np

from controllers.config import SpeedPIDConfig
from controllers.timed_path import TimedPath


class SpeedPID:
    def __init__(self, config: SpeedPIDConfig, dt: float) -> None:
        self.c = config
        self.dt = dt
        self.integral = 0.0
        self.prev_error: float | None = None

    def reset(self) -> None:
        self.integral = 0.0
        self.prev_error = None

    def __call__(self, t: float, speed: float, s_car: float, path: TimedPath) -> float:
        """Acceleration request, m/s^2, at time t for the car at arc length s_car."""
        # the speed asked for a little ahead, to make up for the actuator lag
        _, _, v_ref, _ = path.sample([t + self.c.preview_s])
        error = float(v_ref[0]) - speed
        self.integral = max(-self.c.integral_limit,
                            min(self.c.integral_limit, self.integral + error * self.dt))
        deriv = 0.0 if self.prev_error is None else (error - self.prev_error) / self.dt
        self.prev_error = error
        s_ref = float(_arclength_at_time(path, t))
        accel = self.c.kp * error + self.c.ki * self.integral + self.c.kd * deriv
        accel += self.c.k_station * (s_ref - s_car)
        if self.c.feedforward:
            accel += float(path.acceleration([t])[0])
        return accel if math.isfinite(accel) else 0.0


def _arclength_at_time(path: TimedPath, t: float) -> float:
    return float(np.interp(t, path.t, path.s))
