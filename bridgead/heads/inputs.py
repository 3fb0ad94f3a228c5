"""What the heads read: the model's own outputs, detached, as one typed record.

Shapes: B streams, N agents (the ego's top-k detections), T plan steps, Nm map polylines
of P points.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch

BOUNDARY_CLASS = 1         # bridgead.interface.MAP_CLASSES: lane_divider, road_boundary, ped_crossing


@dataclass(frozen=True)
class HeadInputs:
    path: torch.Tensor                     # (B, T, 2) the chosen planning mode, ego frame
    speed: torch.Tensor                    # (B,) m/s
    command: torch.Tensor                  # (B,)
    agent_xy: torch.Tensor                 # (B, N, 2) box centres
    agent_future: torch.Tensor             # (B, N, T, 2) most likely predicted centres
    agent_velocity: torch.Tensor           # (B, N, 2) box velocities, m/s
    agent_size: torch.Tensor               # (B, N, 2) length, width
    confidence: torch.Tensor               # (B, N)
    classes: torch.Tensor                  # (B, N)
    # (B, N) bool, the agents the speed and gate heads read (None: all); from_model_output
    # keeps only the valid agents and leaves it None. The swerve head reads all agents given.
    agent_valid: torch.Tensor | None = None
    # read by heads with track_velocity (bridgead.heads.displacement)
    agent_track_velocity: torch.Tensor | None = None   # (B, N, 2) m/s
    agent_tracked: torch.Tensor | None = None          # (B, N) bool
    # read by the swerve head
    map_points: torch.Tensor | None = None              # (B, Nm, P, 2) predicted polylines
    map_boundary: torch.Tensor | None = None            # (B, Nm) road-boundary probability

    def replace(self, **changes: torch.Tensor | None) -> HeadInputs:
        return dataclasses.replace(self, **changes)


AGENT_FIELDS = ("agent_xy", "agent_future", "agent_velocity", "agent_size", "confidence", "classes")


def from_model_output(out: dict, speed: torch.Tensor, agent_valid: torch.Tensor | None) -> HeadInputs:
    """The heads' inputs from BridgeAD's outputs, detached: the chosen mode out["plan"]
    (B, T, 2), speed (B,), the decoded boxes, the motion prediction, the box scores and
    classes, and the last map layer; agent_valid (B, N) bool with the same count per row
    (the ego's top-k), or None (all). Only the valid agents are kept (K of them), each with
    its most likely predicted path."""
    path, boxes = out["plan"], out["boxes"]
    t = path.shape[1]
    best = out["motion_scores"].detach().argmax(dim=-1)                                  # (B, N)
    idx = best[:, :, None, None, None].expand(-1, -1, 1, t, 2)
    future = out["motion_offsets"].detach()[..., :t, :].gather(2, idx).squeeze(2) + boxes[:, :, None, :2]
    agents = {"agent_xy": boxes[..., :2], "agent_future": future, "agent_velocity": boxes[..., 7:9],
              "agent_size": boxes[..., 3:5], "confidence": out["box_scores"], "classes": out["box_classes"]}
    if agent_valid is not None:
        keep = agent_valid.nonzero()[:, 1].reshape(agent_valid.shape[0], -1)             # (B, K)
        agents = {k: v.gather(1, keep.reshape(*keep.shape, *([1] * (v.dim() - 2))).expand(
            *keep.shape, *v.shape[2:])) for k, v in agents.items()}
    last = out["map"][-1]
    found = {"path": path, "speed": speed, "command": out["command"], **agents,
             "map_points": last["points"],
             "map_boundary": last["cls"].detach().sigmoid()[..., BOUNDARY_CLASS]}
    return HeadInputs(**{k: v.detach() for k, v in found.items()})
