"""Displacement velocities: each agent's velocity from its displacement between frames.

The heads' second velocity reading.

Why: the box velocity is regressed from one frame's features, and for a car driving
head-on at the ego in its own lane the `cpu` model often reads it backwards (a probe of
`frontal-car-straight` on campaigns/ncap.yaml: +9.5 m/s, moving away, at 45-55 m; the
right sign only from about 13 m). The instance bank's own tracks do not help there: the
propagated instance is moved by that wrong velocity, lands metres from the car, and a
fresh query detects it instead (probed: the confident detections of that car were all
untracked). The detected positions themselves close in at the right rate, so each of the
ego's top-k agents now is matched to the nearest top-k agent of the previous frame (moved
into the current ego frame by the ego's motion) within GATE_M, and its velocity is the
displacement over the time between the frames. Unmatched agents (first frame of a stream,
nothing near) keep their box velocity and are flagged. This testbed's addition, not the
paper's (HeadsConfig.track_velocity); the same function derives the feature
from cached head inputs for training (bridgead.training.speed_head).

Shapes: B streams, K agents now, J agents in the previous frame.
"""

from __future__ import annotations

import torch
from torch import nn

from bridgead.model.geometry import relative_pose
from bridgead.model.streams import StreamState

GATE_M = 8.0      # farthest match (m): a 16 m/s vehicle over 0.5 s; pedestrians move far less


def displacement_velocity(xy: torch.Tensor, velocity: torch.Tensor, prev_xy: torch.Tensor,
                          prev_to_cur: torch.Tensor, dt: torch.Tensor, prev_valid: torch.Tensor
                          ) -> tuple[torch.Tensor, torch.Tensor]:
    """xy (B, K, 2) agents now (ego frame), velocity (B, K, 2) their box velocities,
    prev_xy (B, J, 2) the previous frame's agents in its own ego frame, prev_to_cur
    (B, 4, 4) the transform from the previous ego frame to this one, dt (B,) s between the
    frames, prev_valid (B,) bool whether there is a previous frame -> velocity (B, K, 2)
    m/s (the displacement from the nearest previous agent within GATE_M over dt, else the
    box velocity) and matched (B, K) bool. Computed in float64, returned in xy's dtype."""
    pose = prev_to_cur.to(torch.float64)
    prev = prev_xy.to(torch.float64)
    moved = prev @ pose[:, :2, :2].transpose(1, 2) + pose[:, None, :2, 3]                # (B, J, 2)
    now = xy.to(torch.float64)
    b, k = xy.shape[:2]
    if prev.shape[1] == 0:
        return velocity.clone(), torch.zeros(b, k, dtype=torch.bool, device=xy.device)
    dist = (now[:, :, None] - moved[:, None]).norm(dim=-1)                               # (B, K, J)
    nearest, index = dist.min(dim=-1)                                                    # (B, K)
    dt = dt.to(torch.float64)
    matched = prev_valid[:, None] & (dt[:, None] > 0) & (nearest <= GATE_M)
    source = moved.gather(1, index[..., None].expand(-1, -1, 2))                         # (B, K, 2)
    displaced = (now - source) / dt.clamp(min=1e-3)[:, None, None]
    return torch.where(matched[..., None], displaced, velocity.to(torch.float64)).to(xy.dtype), matched


class DisplacementTracker(StreamState, nn.Module):
    """Per stream, the last frame's top-k agent positions and pose, for displacement_velocity
    (reset(mask) from StreamState)."""

    def __init__(self) -> None:
        super().__init__()
        self.state: dict[str, torch.Tensor] | None = None

    def forward(self, xy: torch.Tensor, velocity: torch.Tensor, ego2world: torch.Tensor,
                timestamp: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """xy, velocity (B, K, 2) this frame's agents, ego2world (B, 4, 4), timestamp (B,)
        -> (velocity (B, K, 2), matched (B, K)); remembers this frame for the next."""
        b = xy.shape[0]
        pose = ego2world.detach().to(torch.float64)
        st = self.state
        if st is None or st["valid"].shape[0] != b or st["xy"].shape[1] != xy.shape[1]:
            st = {"xy": torch.zeros_like(xy), "ego2world": pose.clone(),
                  "timestamp": torch.zeros(b, dtype=torch.float64, device=xy.device),
                  "valid": torch.zeros(b, dtype=torch.bool, device=xy.device)}
        prev_to_cur = relative_pose(st["ego2world"], pose)
        dt = timestamp.detach().to(torch.float64) - st["timestamp"]
        out = displacement_velocity(xy.detach(), velocity.detach(), st["xy"], prev_to_cur, dt, st["valid"])
        self.state = {"xy": xy.detach().clone(), "ego2world": pose.clone(),
                      "timestamp": timestamp.detach().to(torch.float64).clone(),
                      "valid": torch.ones(b, dtype=torch.bool, device=xy.device)}
        return out
