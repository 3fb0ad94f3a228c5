"""Open-loop planning metrics: L2 displacement and box collision rate at 1/2/3 s.

L2 (VAD's and SparseDrive's evaluation, which BridgeAD follows): for horizon h in
{1, 2, 3} s, the error of a frame is the mean over the waypoints up to h (2h waypoints
at 2 Hz) of the Euclidean distance between planned and ground-truth ego positions;
the metric is its mean over frames with valid ground truth. "avg" is the mean of the
three horizons.

Collision rate (BEV-Planner, Li et al. 2024, and SparseDrive's planning metric): the
ego's box (its length/width, centred ahead of the rear axle by the stored offset, with
the heading of the planned path at that waypoint) is placed at each planned waypoint
and tested for overlap against every ground-truth agent's box at the same future time
(its future centre, its size, the heading of its future motion). The rate at horizon
h is the mean over frames and over the waypoints up to h of the per-waypoint collision
indicator.
"""

from __future__ import annotations

import math

import numpy as np

from bridgead.data.cruise import cruise_extrapolation, deviation_from_cruise
from bridgead.data.format import KeyFrame
from bridgead.evaluation.boxes import bev_corners
from bridgead.planar import corners_overlap

HORIZONS_S = (1, 2, 3)
STEPS_PER_S = 2


def _headings(path: np.ndarray, start_heading: float) -> np.ndarray:
    """(T,) heading at each point of a (T, 2) path, from the displacement into it."""
    prev = np.vstack([[0.0, 0.0], path[:-1]])
    d = path - prev
    headings = np.empty(len(path))
    last = start_heading
    for i, (dx, dy) in enumerate(d):
        if math.hypot(dx, dy) > 0.05:          # standing still keeps the previous heading
            last = math.atan2(dy, dx)
        headings[i] = last
    return headings


def agent_future_yaws(frame: KeyFrame, agent: int) -> np.ndarray:
    """(T_mot,) heading of an agent's ground-truth future box at each step: the direction
    of its motion into that step, its current yaw until it moves (and while it stands)."""
    fut = frame.gt_future[agent]
    start = frame.gt_boxes[agent, :2]
    prev = np.vstack([start, fut[:-1]])
    yaws = np.empty(len(fut))
    last = float(frame.gt_boxes[agent, 6])
    for t in range(len(fut)):
        d = fut[t] - prev[t]
        if math.hypot(*d) > 0.05:
            last = math.atan2(d[1], d[0])
        yaws[t] = last
    return yaws


def collisions(frame: KeyFrame, plan: np.ndarray) -> np.ndarray:
    """(T_plan,) bool: does the ego box at planned waypoint t overlap an agent's box at time t?"""
    length, width = frame.ego_size
    headings = _headings(plan, 0.0)
    hits = np.zeros(len(plan), bool)
    agent_yaws = [agent_future_yaws(frame, a) for a in range(len(frame.gt_boxes))]
    for t, ((x, y), h) in enumerate(zip(plan, headings, strict=True)):
        cx, cy = x + frame.ego_box_offset * math.cos(h), y + frame.ego_box_offset * math.sin(h)
        ego = bev_corners(cx, cy, length, width, h)
        for a in range(len(frame.gt_boxes)):
            if not frame.gt_future_valid[a, t]:
                continue
            ax, ay = frame.gt_future[a, t]
            if math.hypot(ax - cx, ay - cy) > length + frame.gt_boxes[a, 3] + 1.0:
                continue                                      # too far to touch
            other = bev_corners(ax, ay, frame.gt_boxes[a, 3], frame.gt_boxes[a, 4], agent_yaws[a][t])
            if corners_overlap(ego, other):
                hits[t] = True
                break
    return hits


HARD_FRAME_M = 1.0      # a frame is "hard" when the expert departs from cruising by more (m)


# A "stopped-obstacle" frame: an actor standing (speed below STILL_MPS) in the ego lane
# (|y| < LANE_HALF_M) STOP_AHEAD_M ahead while the ego drives faster than MOVING_MPS: the
# state a planner must brake or swerve in, and the one the campaigns' threats lead to.
STILL_MPS, LANE_HALF_M, STOP_AHEAD_M, MOVING_MPS = 0.5, 1.8, (6.0, 25.0), 6.0


def is_stopped_obstacle_frame(frame: KeyFrame) -> bool:
    """Does a standing actor block the ego lane 6-25 m ahead while the ego moves > 6 m/s?"""
    boxes = np.asarray(frame.gt_boxes, np.float64)
    if len(boxes) == 0 or frame.speed <= MOVING_MPS:
        return False
    still = np.hypot(boxes[:, 7], boxes[:, 8]) < STILL_MPS
    lo, hi = STOP_AHEAD_M
    ahead = (boxes[:, 0] > lo) & (boxes[:, 0] < hi) & (np.abs(boxes[:, 1]) < LANE_HALF_M)
    return bool(np.any(still & ahead))


FrameErrors = dict[int, tuple[float, float]]     # horizon (s) -> (L2 m, collision rate)


def _frame_errors(frame: KeyFrame, plan: np.ndarray, with_collisions: bool = True) -> FrameErrors:
    """A frame's L2 and collision rate up to each horizon whose ego future is all valid
    (collision rate NaN without `with_collisions`)."""
    plan = np.asarray(plan, np.float64)
    valid = np.asarray(frame.ego_future_valid, bool)
    dist = np.linalg.norm(plan - frame.ego_future, axis=1)
    hit = collisions(frame, plan) if with_collisions else np.full(len(plan), np.nan)
    errors: FrameErrors = {}
    for h in HORIZONS_S:
        n = h * STEPS_PER_S
        if valid[:n].all():
            errors[h] = (float(dist[:n].mean()), float(hit[:n].mean()))
    return errors


def _aggregate(errors: list[FrameErrors]) -> dict[str, float]:
    """plan_l2_{h}s, plan_collision_{h}s, their averages and plan_frames over the frames' errors."""
    out: dict[str, float] = {}
    for h in HORIZONS_S:
        values = [e[h] for e in errors if h in e]
        out[f"plan_l2_{h}s"] = float(np.mean([v[0] for v in values])) if values else float("nan")
        out[f"plan_collision_{h}s"] = float(np.mean([v[1] for v in values])) if values else float("nan")
    out["plan_l2_avg"] = float(np.mean([out[f"plan_l2_{h}s"] for h in HORIZONS_S]))
    out["plan_collision_avg"] = float(np.mean([out[f"plan_collision_{h}s"] for h in HORIZONS_S]))
    out["plan_frames"] = sum(HORIZONS_S[-1] in e for e in errors)
    return out


def oracle_mode(frame: KeyFrame, modes: np.ndarray) -> np.ndarray:
    """The mode (T, 2) of `modes` (M, T, 2) nearest the expert's future in hindsight (least
    mean distance over the valid waypoints; the first mode when none is valid)."""
    modes = np.asarray(modes, np.float64)
    valid = np.asarray(frame.ego_future_valid, bool)
    if not valid.any():
        return modes[0]
    dist = np.linalg.norm(modes[:, valid] - frame.ego_future[valid], axis=-1).mean(axis=-1)   # (M,)
    return modes[int(np.argmin(dist))]


def planning_metrics(frames: list[KeyFrame], plans: list[np.ndarray],
                     modes: list[np.ndarray] | None = None) -> dict[str, float]:
    """L2 (m) and collision rate at 1/2/3 s and averaged, over frames with full ego futures.

    Also, because a model that only keeps its speed scores well on mostly-cruising data:
    `cruise_l2_avg`, the average L2 of driving straight on at the current speed (what the
    ego status alone predicts; bridgead.data.cruise), and `plan_l2_avg_hard` /
    `cruise_l2_avg_hard` / `plan_collision_avg_hard` on the frames where the expert
    departs from cruising by more than HARD_FRAME_M (`plan_frames_hard` of them).
    With `modes` (per frame the commanded planning modes, (M, T, 2)): `plan_l2_avg_oracle`
    and `plan_l2_avg_hard_oracle`, the L2 of the best mode in hindsight (oracle_mode).
    The gap between the plan's L2 and the oracle's is what the mode scores lose; the
    oracle's own L2 is what the modes' shapes lose. The same, suffixed `_stopped`, on the
    `plan_frames_stopped` frames of is_stopped_obstacle_frame (NaN when there are none).
    """
    model = [_frame_errors(f, p) for f, p in zip(frames, plans, strict=True)]
    cruise = [_frame_errors(f, cruise_extrapolation(f.speed, len(f.ego_future)), with_collisions=False)
              for f in frames]
    hard = [i for i, f in enumerate(frames) if deviation_from_cruise(f) > HARD_FRAME_M]
    out = _aggregate(model)
    out["cruise_l2_avg"] = _aggregate(cruise)["plan_l2_avg"]
    sub = _aggregate([model[i] for i in hard])
    out["plan_l2_avg_hard"] = sub["plan_l2_avg"]
    out["plan_collision_avg_hard"] = sub["plan_collision_avg"]
    out["plan_frames_hard"] = sub["plan_frames"]
    out["cruise_l2_avg_hard"] = _aggregate([cruise[i] for i in hard])["plan_l2_avg"]
    stopped = [i for i, f in enumerate(frames) if is_stopped_obstacle_frame(f)]
    sub = _aggregate([model[i] for i in stopped])
    out["plan_l2_avg_stopped"] = sub["plan_l2_avg"]
    out["plan_collision_avg_stopped"] = sub["plan_collision_avg"]
    out["plan_frames_stopped"] = sub["plan_frames"]
    out["cruise_l2_avg_stopped"] = _aggregate([cruise[i] for i in stopped])["plan_l2_avg"]
    if modes is not None:
        oracle = [_frame_errors(f, oracle_mode(f, m), with_collisions=False)
                  for f, m in zip(frames, modes, strict=True)]
        out["plan_l2_avg_oracle"] = _aggregate(oracle)["plan_l2_avg"]
        out["plan_l2_avg_hard_oracle"] = _aggregate([oracle[i] for i in hard])["plan_l2_avg"]
        out["plan_l2_avg_stopped_oracle"] = _aggregate([oracle[i] for i in stopped])["plan_l2_avg"]
    return out
