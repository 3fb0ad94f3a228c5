"""Stanley (Hoffmann et al. 2007, the DARPA Grand Challenge controller) with the PID speed loop.

Steering = heading error + atan(k e / (k_soft + v)), e the cross-track error of the
front axle from the path the front axle follows, plus optional yaw-rate damping against
the path's yaw rate and (by default) the feedforward steering of the path's curvature.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.config import StanleyConfig
from controllers.interface import Actuation, PredictedObstacle, TrackerStepInfo, VehicleState, wrap_angle
from controllers.pure_pursuit import predict_pose
from controllers.speed_pid import SpeedPID
from controllers.timed_path import TimedPath, project_polyline
from controllers.tracker_base import TrackerBase


class Stanley(TrackerBase):
    name = "stanley"

    def __init__(self, config: StanleyConfig) -> None:
        super().__init__(config)
        self.speed_loop = SpeedPID(config.speed, config.dt)

    def _reset(self, state: VehicleState) -> None:
        self.speed_loop.reset()

    def _control(self, state: VehicleState, path: TimedPath,
                 obstacles: list[PredictedObstacle] | None) -> tuple[Actuation, TrackerStepInfo]:
        c, veh = self.config, self.vehicle
        v = max(state.vx, 0.0)
        wb = veh.wheelbase_m
        x, y, yaw = predict_pose(state, state.steering, c.latency_comp_s, wb)
        front = np.array([x + wb * math.cos(yaw), y + wb * math.sin(yaw)])
        s_rear, _, _, _ = path.project(np.array([x, y]))
        front_xy, front_s = path.front_axle_path(wb)
        s_front, cross, yaw_ref, i = project_polyline(front_xy, path.yaw, front_s, front)
        heading_error = float(wrap_angle(yaw_ref - yaw))
        steering = heading_error - math.atan2(c.k_gain * cross, c.k_soft_mps + v)
        if c.curvature_feedforward:
            # the steering that holds the path's curvature at the rear axle (Stanley has none of its own)
            kappa_rear = float(np.interp(s_rear, path.s, path.kappa))
            steering += math.atan((wb + veh.understeer_s2pm * v * v) * kappa_rear)
        if c.k_yaw_rate > 0.0:
            kappa = float(path.kappa[i])
            steering -= c.k_yaw_rate * (state.yaw_rate - v * kappa)
        accel = self.speed_loop(state.t, v, s_rear, path)
        info = TrackerStepInfo(predicted_xy=front_xy[i][None, :], status="ok",
                               extra={"cross_track_m": cross, "heading_error_rad": heading_error})
        return Actuation(steering, accel), info
