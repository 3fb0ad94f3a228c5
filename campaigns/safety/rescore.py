"""Collision-aware re-scoring of planning modes, from the planner's own aux outputs.

In the style of SparseDrive's planning post-processing (swc-17/SparseDrive,
`HierarchicalPlanningDecoder.rescore`): every planning mode is checked against the
detected agents moving along their most likely predicted mode, step by step over the
plan horizon; detections scoring below 0.5 are ignored; the ego footprint is inflated
by 10 %; a mode that overlaps any agent at any step is pushed down by 999 unless every
mode collides, in which case the scores are kept (nothing better exists); the
highest-scoring mode is then chosen. Never ground truth: only `PlanAux`.

Differences from SparseDrive, on purpose: rectangles are tested with the separating
axis theorem instead of corners-in-box (which misses crossed overlaps); the ego box
sits at this testbed's footprint centre ahead of the rear axle; agents without
predicted motion are held where they were detected.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bridgead.interface import PLAN_DT, PlanAux
from bridgead.planar import boxes_overlap, path_headings

SCORE_PENALTY = 999.0     # SparseDrive's offset for colliding modes


@dataclass(frozen=True)
class EgoFootprint:
    """The ego's plan-time footprint. length, width: m; centre_ahead_m: footprint centre
    ahead of the rear axle (the ego-frame origin), m."""

    length: float = 4.5
    width: float = 1.85
    centre_ahead_m: float = 1.4

    @classmethod
    def of_testbed_car(cls) -> EgoFootprint:
        from worlds.vehicle import VehicleParams  # the shipped physical car
        p = VehicleParams()
        return cls(length=p.length, width=p.width, centre_ahead_m=p.length / 2 - p.rear_overhang)


@dataclass(frozen=True)
class RescoreParams:
    score_threshold: float = 0.5     # detections below are ignored (SparseDrive)
    dim_scale: float = 1.1           # ego footprint inflation (SparseDrive)
    static_dist_m: float = 0.5       # a trajectory moving less keeps its start heading (SparseDrive)


@dataclass
class ModeCheck:
    """Per-mode result. collides (M,) bool; first_step (M,) index of the first colliding
    plan step or -1; scores (M,) after re-scoring; chosen: index; all_collide: bool."""

    collides: np.ndarray
    first_step: np.ndarray
    scores: np.ndarray
    chosen: int
    all_collide: bool


def agent_boxes_over_plan(aux: PlanAux, steps: int, params: RescoreParams,
                          include_start: bool = False) -> np.ndarray:
    """(N', steps, 5) boxes of the confident detected agents at plan steps 1..steps (t + 0.5 k),
    moving along their most likely predicted mode (held in place without motion); with
    include_start (N', steps + 1, 5), the detected box first."""
    if aux.boxes is None or len(aux.boxes) == 0:
        return np.zeros((0, steps + int(include_start), 5))
    boxes = np.asarray(aux.boxes, dtype=float).reshape(-1, 7)
    keep = np.ones(len(boxes), dtype=bool)
    if aux.box_scores is not None:
        keep &= np.asarray(aux.box_scores, dtype=float) >= params.score_threshold
    start = boxes[:, [0, 1]]
    if aux.motion is not None and np.asarray(aux.motion).shape[0] == len(boxes):
        motion = np.asarray(aux.motion, dtype=float)              # (N, Mm, T_MOT, 2)
        if aux.motion_scores is not None:
            best = np.argmax(np.asarray(aux.motion_scores, dtype=float), axis=1)
        else:
            best = np.zeros(len(boxes), dtype=int)
        future = motion[np.arange(len(boxes)), best, :steps]          # (N, steps, 2)
        if future.shape[1] < steps:   # a short prediction: hold its last position
            pad = np.repeat(future[:, -1:], steps - future.shape[1], axis=1)
            future = np.concatenate([future, pad], axis=1)
    else:
        future = np.repeat(start[:, None], steps, axis=1)
    path = np.concatenate([start[:, None], future], axis=1)           # (N, steps + 1, 2)
    yaw = path_headings(path, boxes[:, 6], params.static_dist_m)
    dims = np.broadcast_to(boxes[:, None, [3, 4]], (len(boxes), steps + 1, 2))
    out = np.concatenate([path, dims, yaw[..., None]], axis=-1)
    out = out[keep & np.all(np.isfinite(out), axis=(1, 2))]
    return out if include_start else out[:, 1:]


def ego_boxes_over_plan(modes: np.ndarray, ego: EgoFootprint, params: RescoreParams) -> np.ndarray:
    """(M, T, 5) ego footprints at the plan waypoints of modes (M, T, 2) (ego frame, rear axle)."""
    m, t, _ = modes.shape
    path = np.concatenate([np.zeros((m, 1, 2)), modes], axis=1)        # plans start at the rear axle
    yaw = path_headings(path, 0.0, params.static_dist_m)[:, 1:]
    centre = modes + ego.centre_ahead_m * np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
    dims = np.broadcast_to([ego.length * params.dim_scale, ego.width * params.dim_scale], (m, t, 2))
    return np.concatenate([centre, dims, yaw[..., None]], axis=-1)


def check_modes(aux: PlanAux, ego: EgoFootprint, params: RescoreParams = RescoreParams(),
                candidates: np.ndarray | None = None) -> ModeCheck:
    """Check every planning mode of `aux` against the predicted agents and re-score.

    candidates: optional (M,) bool, the modes eligible for the current command (all when None).
    The planner's own choice (`aux.chosen_mode`) stays when it is free: only colliding
    modes are dropped, so a free road never changes the plan.
    """
    modes = np.asarray(aux.plan_modes, dtype=float)                    # (M, T, 2)
    m, steps = modes.shape[:2]
    scores = (np.zeros(m) if aux.plan_scores is None else np.asarray(aux.plan_scores, dtype=float).copy())
    eligible = np.ones(m, dtype=bool) if candidates is None else np.asarray(candidates, dtype=bool)
    ego_boxes = ego_boxes_over_plan(modes, ego, params)                 # (M, T, 5)
    agents = agent_boxes_over_plan(aux, steps, params)                  # (N, T, 5)
    if len(agents):
        hit = boxes_overlap(ego_boxes[:, None], agents[None])           # (M, N, T)
        per_step = hit.any(axis=1)                                      # (M, T)
    else:
        per_step = np.zeros((m, steps), dtype=bool)
    collides = per_step.any(axis=1)
    first = np.where(collides, np.argmax(per_step, axis=1), -1)
    all_collide = bool(np.all(collides[eligible]))
    if not all_collide:
        scores = scores - SCORE_PENALTY * (collides & eligible)
    masked = np.where(eligible, scores, -np.inf)
    chosen = int(np.argmax(masked))
    original = aux.chosen_mode
    if original is not None and 0 <= original < m and (not collides[original] or all_collide):
        chosen = int(original)
    return ModeCheck(collides=collides, first_step=first, scores=scores, chosen=chosen,
                     all_collide=all_collide)


def time_of_step(step: int) -> float:
    """Plan step index (0 = first waypoint) -> s after the plan time."""
    return (step + 1) * PLAN_DT
