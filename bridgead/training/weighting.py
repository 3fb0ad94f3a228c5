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

from bridgead.data.cruise import deviation_from_cruise
from bridgead.data.format import KeyFrame


def plan_loss_weights(frames: list[KeyFrame], gain: float, cap_m: float) -> np.ndarray:
    """(B,) weights 1 + gain * min(deviation, cap_m) (deviation in m, `deviation_from_cruise`)."""
    if gain < 0 or cap_m <= 0:
        raise ValueError(f"plan weighting needs gain >= 0 and cap_m > 0, got {gain}, {cap_m}")
    dev = np.array([deviation_from_cruise(f) for f in frames], np.float64)
    return (1.0 + gain * np.minimum(dev, cap_m)).astype(np.float32)
