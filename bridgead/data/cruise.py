"""The cruising reference: what the ego status alone predicts of the expert's future.

Driving straight on at the current speed. Training weights frames by how far the expert
departs from it (bridgead.training.weighting); the open-loop evaluation reports its L2
as a baseline and splits the planning L2 into frames near and far from it.
"""

from __future__ import annotations

import numpy as np

from bridgead.data.format import KeyFrame
from bridgead.interface import PLAN_DT


def cruise_extrapolation(speed: float, steps: int, dt: float = PLAN_DT) -> np.ndarray:
    """(steps, 2) rear-axle positions, ego frame, of driving straight on at constant
    speed (m/s), at t = dt ... steps * dt; the model's batched torch twin is
    bridgead.model.bridgead.cruise_prior. (Not constant yaw rate: the stored yaw rate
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
