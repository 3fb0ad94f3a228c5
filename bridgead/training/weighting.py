"""Hard-example weights for the planning loss.

Why: most key frames are cruising, where the expert's future is what the ego status alone
predicts (keep the speed). A model that learns only that reaches a low planning
loss while ignoring the perceived agents, and then drives into a stopped car. Weighting
each frame's planning loss by how far the expert departs from that extrapolation puts
the gradient on the frames where perception must change the plan (braking for a lead
vehicle, swerving around a stopped one, yielding to a crossing pedestrian).
"""

from __future__ import annotations

import numpy as np

from bridgead.data.format import KeyFrame

PLAN_DT_S = 0.5        # key-frame spacing of the ego future (DESIGN.md: 6 waypoints, 0.5 ... 3.0 s)


def cruise_extrapolation(speed: float, steps: int, dt: float = PLAN_DT_S) -> np.ndarray:
    """(steps, 2) rear-axle positions, ego frame, of driving straight on at constant
    speed (m/s), at t = dt ... steps * dt. (Not constant yaw rate: the stored yaw rate
    carries the lane keeping's oscillation, and extrapolating it deviates more than this.)"""
    t = dt * np.arange(1, steps + 1)
    return np.stack([speed * t, np.zeros_like(t)], axis=-1)


def deviation_from_cruise(frame: KeyFrame) -> float:
    """Mean distance (m) between the expert's valid future waypoints and driving straight
    on at the current speed; 0 when no waypoint is valid."""
    valid = np.asarray(frame.ego_future_valid, bool)
    if not valid.any():
        return 0.0
    cruise = cruise_extrapolation(frame.speed, len(valid))
    return float(np.linalg.norm(np.asarray(frame.ego_future)[valid] - cruise[valid], axis=-1).mean())


def plan_loss_weights(frames: list[KeyFrame], gain: float, cap_m: float) -> np.ndarray:
    """(B,) weights 1 + gain * min(deviation, cap_m) (deviation in m, `deviation_from_cruise`)."""
    if gain < 0 or cap_m <= 0:
        raise ValueError(f"plan weighting needs gain >= 0 and cap_m > 0, got {gain}, {cap_m}")
    dev = np.array([deviation_from_cruise(f) for f in frames], np.float64)
    return (1.0 + gain * np.minimum(dev, cap_m)).astype(np.float32)
