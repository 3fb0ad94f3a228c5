"""Frame helpers shared by the planners (ego frame: x forward, y left, at the rear axle)."""

from __future__ import annotations

import numpy as np

from bridgead.interface import PLAN_DT, T_PLAN, Observation

PLAN_TIMES = PLAN_DT * np.arange(1, T_PLAN + 1)   # (T_PLAN,) s after the observation


def world_to_ego(ego2world: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """World points (..., 2) -> ego frame (..., 2)."""
    r = ego2world[:2, :2]
    return (np.asarray(xy, dtype=float) - ego2world[:2, 3]) @ r


def ego_to_world(ego2world: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Ego-frame points (..., 2) -> world (..., 2)."""
    return np.asarray(xy, dtype=float) @ ego2world[:2, :2].T + ego2world[:2, 3]


def ego_pose(observation: Observation) -> tuple[np.ndarray, float]:
    """World position (2,) of the rear-axle centre and yaw (rad)."""
    m = observation.ego2world
    return m[:2, 3].astype(float), float(np.arctan2(m[1, 0], m[0, 0]))
