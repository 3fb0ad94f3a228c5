"""Hand-made key frames with known ground truth (no simulator), for the metric and target tests."""

from __future__ import annotations

import numpy as np

from bridgead.data.format import KeyFrame
from bridgead.interface import T_MOT, T_PLAN


def key_frame(boxes=None, future=None, valid=None, ego_future=None, speed: float = 10.0) -> KeyFrame:
    """A frame whose agents are `boxes` (N, 9) standing still unless `future` (N, T_MOT, 2)
    is given, the ego at `speed` and its expert future straight ahead at 10 m/s unless
    `ego_future` (T_PLAN, 2) is given (ego 4.5 x 1.9 m, box centre 1.3 m ahead of the axle)."""
    boxes = np.zeros((0, 9)) if boxes is None else boxes
    n = len(boxes)
    straight = np.stack([np.arange(1, T_PLAN + 1) * 5.0, np.zeros(T_PLAN)], axis=1)   # 10 m/s ahead
    return KeyFrame(
        timestamp=0.0, intrinsics=np.zeros((6, 3, 3)), cam2ego=np.zeros((6, 4, 4)), ego2world=np.eye(4),
        speed=speed, yaw_rate=0.0, velocity=np.array([speed, 0]), acceleration=np.zeros(2),
        canbus=np.zeros(16), command=2, gt_boxes=np.asarray(boxes, float),
        gt_classes=np.zeros(n, np.int64), gt_ids=np.arange(n), gt_future=(
            np.repeat(np.asarray(boxes, float)[:, None, :2], T_MOT, 1) if future is None else future),
        gt_future_valid=np.ones((n, T_MOT), bool) if valid is None else valid,
        ego_future=straight if ego_future is None else ego_future, ego_future_valid=np.ones(T_PLAN, bool))
