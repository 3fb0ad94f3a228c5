"""Target distances of the speed and gate heads: the expert's, capped where the chosen path is blocked.

Why a cap: the head times the path the model chose, and the expert's distance along its
own future only fits that path when the two paths agree. Where they do not (the
expert swerves round an oncoming car, the model keeps its lane), the expert's distance
drives the chosen path into the car at full speed: measured on campaigns/ncap.yaml,
the head fitted on the expert's distance alone left every frontal run a collision at
about 86 % of the reference impact speed (docs/training.md, "Clearance-capped
targets"). The capped target is, at each plan step, the expert's distance or, if less,
how far the ego's front can be along the chosen path at that time without entering a
ground-truth agent's box (the agent's future centre, size and heading at the same
time), never negative and never decreasing over the steps (a later block also holds
the earlier steps back). Ground truth is used only to make the target; the head still
reads the model's own detections and predictions.

Only agents whose centre is ahead of the ego's rear axle now can block (a car
following the ego does not make it brake). Shapes: F frames, N agents, T plan steps.
"""

from __future__ import annotations

import numpy as np
import torch

from bridgead.data.format import KeyFrame
from bridgead.evaluation.planning import agent_future_yaws
from bridgead.heads.path_frame import arc_lengths, drive_along, path_coordinates
from bridgead.planar import box_corners

LATERAL_MARGIN_M = 0.3     # an agent this close beside the ego's sides blocks its path
GAP_M = 1.0                # the ego's front stops this far short of a blocking agent


def _agent_corners(frames: list[KeyFrame], t: int) -> tuple[np.ndarray, np.ndarray]:
    """Every frame's ground-truth agents over the first t future steps, padded to the
    scene's largest count: corners (F, N, t, 4, 2) and whether they count (F, N, t)."""
    n = max([len(f.gt_boxes) for f in frames] + [1])
    corners = np.zeros((len(frames), n, t, 4, 2))
    counts = np.zeros((len(frames), n, t), bool)
    for i, frame in enumerate(frames):
        for a in range(len(frame.gt_boxes)):
            box = frame.gt_boxes[a]
            yaws = agent_future_yaws(frame, a)[:t]
            size = np.broadcast_to(box[3:5], (t, 2))
            corners[i, a] = box_corners(frame.gt_future[a, :t], size, yaws)
            counts[i, a] = frame.gt_future_valid[a, :t] & (box[0] > 0.0)
    return corners, counts


def clear_distance(frames: list[KeyFrame], paths: np.ndarray, expert_future: np.ndarray) -> np.ndarray:
    """(F, T) how far (m) the ego's rear axle can be along each frame's chosen path (F, T, 2)
    at each step without its front entering an agent's box then (GAP_M short of it), over
    the agents within the ego's width (plus LATERAL_MARGIN_M each side) that are not
    behind the ego; +inf when nothing blocks, negative when a block reaches the ego's
    front. "Behind": the agent's far end (plus GAP_M) is short of the ego's rear, the ego
    going on from its capped distance of the step before by the expert's step then (the
    expert's future (F, T, 2)): a car crossing the path after the ego went by does not
    block, and nothing lets the ego through a car it was held behind."""
    f, t, _ = paths.shape
    corners, counts = _agent_corners(frames, t)
    n = corners.shape[1]
    path = torch.as_tensor(paths, dtype=torch.float64)
    points = torch.as_tensor(corners.reshape(f, n, t * 4, 2))
    s, side = path_coordinates(points, path)
    # The distance to the path with the side's sign: path_coordinates' side is the offset
    # from the nearest segment's line, which for a point behind the ego is its lateral
    # coordinate however far back it is.
    nearest = drive_along(path, s.reshape(f, -1)).reshape(f, n, t * 4, 2)
    side = torch.where(side < 0, -1.0, 1.0) * (points - nearest).norm(dim=-1)
    s, side = s.reshape(f, n, t, 4), side.reshape(f, n, t, 4)
    half_width = torch.tensor([fr.ego_size[1] / 2.0 + LATERAL_MARGIN_M for fr in frames],
                              dtype=torch.float64)[:, None]
    front = torch.tensor([fr.ego_box_offset + fr.ego_size[0] / 2.0 for fr in frames], dtype=torch.float64)
    rear = torch.tensor([fr.ego_box_offset - fr.ego_size[0] / 2.0 for fr in frames], dtype=torch.float64)
    expert = arc_lengths(torch.as_tensor(expert_future, dtype=torch.float64))           # (F, T)
    beside = (side.amin(dim=-1) < half_width[..., None]) & (side.amax(dim=-1) > -half_width[..., None])
    blocks = beside & torch.as_tensor(counts)                                           # (F, N, T)
    start, end = s.amin(dim=-1), s.amax(dim=-1)                                         # (F, N, T)
    clear = torch.full((f, t), float("inf"), dtype=torch.float64)
    driven = torch.zeros(f, dtype=torch.float64)             # the capped distance of the step before
    for step in range(t):
        # Where the ego would be going on from there at the expert's pace: an agent whose
        # far end is short of its rear then is behind it (crossed behind, or following).
        going_on = driven + expert[:, step] - (expert[:, step - 1] if step else 0.0)
        ahead = blocks[:, :, step] & (end[:, :, step] + GAP_M > (going_on + rear)[:, None])
        first = torch.where(ahead, start[:, :, step], torch.full_like(start[:, :, step], float("inf")))
        clear[:, step] = first.amin(dim=1) - front - GAP_M
        driven = torch.minimum(expert[:, step], clear[:, step]).clamp(min=0.0)   # >= capped_progress
    return clear.numpy()


def capped_progress(expert_future: np.ndarray, clear: np.ndarray) -> np.ndarray:
    """expert_future (F, T, 2), clear (F, T) from clear_distance -> (F, T) the target
    distances: the expert's distance along its future, at most the clear distance, at
    least 0, non-decreasing over the steps."""
    expert = arc_lengths(torch.as_tensor(expert_future, dtype=torch.float64)).numpy()
    capped = np.minimum(expert, np.maximum(clear, 0.0))
    return np.minimum.accumulate(capped[:, ::-1], axis=1)[:, ::-1].copy()
