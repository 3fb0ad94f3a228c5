"""Open-loop evaluation of a checkpoint on a generated split.

Each scene is played frame by frame through the model (and the plan-refinement heads the
run chooses, bridgead.heads), batch 1, its memory queue and
instance bank reset at the scene's start (as in closed loop), and the outputs are
scored against the stored ground truth: planning (planning.py), detection
(detection.py), tracking (tracking.py), motion (motion.py) and map (mapping.py).
Definitions and sources: docs/training.md, "Open-loop metrics".
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import torch

from bridgead.data.batching import frames_to_batch
from bridgead.data.stream import SceneDataset
from bridgead.evaluation.detection import FrameBoxes, detection_metrics
from bridgead.evaluation.mapping import map_metrics
from bridgead.evaluation.motion import motion_metrics
from bridgead.evaluation.planning import planning_metrics
from bridgead.evaluation.tracking import tracking_metrics
from bridgead.heads.config import HeadsChoice

MOTION_SCORE_THRESHOLD = 0.3     # the adapter's default aux threshold: the agents a planner "sees"
MAP_MIN_SCORE = 0.05             # (query, class) pairs below this are not map predictions


def _gt_boxes(frame) -> FrameBoxes:
    n = len(frame.gt_boxes)
    return FrameBoxes(np.asarray(frame.gt_boxes, np.float64), np.asarray(frame.gt_classes, np.int64),
                      np.ones(n), np.asarray(frame.gt_ids, np.int64))


def _pred_boxes(out: dict, tracked_only: bool) -> FrameBoxes:
    boxes = out["boxes"][0].detach().cpu().numpy().astype(np.float64)
    scores = out["box_scores"][0].detach().cpu().numpy().astype(np.float64)
    classes = out["box_classes"][0].detach().cpu().numpy().astype(np.int64)
    ids = out["track_ids"][0].detach().cpu().numpy().astype(np.int64)
    keep = ids >= 0 if tracked_only else np.ones(len(ids), bool)
    return FrameBoxes(boxes[keep], classes[keep], scores[keep], ids[keep])


def _pred_map(out: dict) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    last = out["map"][-1]
    points = last["points"][0].detach().cpu().numpy().astype(np.float64)       # (Nm, P, 2)
    probs = last["cls"][0].detach().sigmoid().cpu().numpy()                    # (Nm, classes)
    lines, classes, scores = [], [], []
    for q in range(points.shape[0]):
        for c in range(probs.shape[1]):
            if probs[q, c] >= MAP_MIN_SCORE:
                lines.append(points[q])
                classes.append(c)
                scores.append(float(probs[q, c]))
    return lines, np.array(classes, np.int64), np.array(scores)


def evaluate(checkpoint: Path, data: Path | tuple[Path, ...], device: str = "cpu",
             max_scenes: int | None = None, progress: bool = True,
             swerve_keep_margin: float | None = None, heads: HeadsChoice = "all") -> dict:
    """All open-loop metrics of `checkpoint` on the scenes under `data` (one directory, or
    several taken as one split), with the heads `heads` chooses ("all", "none" or a list;
    bridgead.heads) and the swerve head's keep margin `swerve_keep_margin` (None: the
    checkpoint's)."""
    from bridgead.heads.loading import load_model_with_heads

    model, meta = load_model_with_heads(checkpoint, None, device, heads=heads, keep_margin=swerve_keep_margin)
    cfg = model.config
    swerve = model.heads.swerve if model.heads is not None else None
    dataset = SceneDataset(data)
    n_scenes = len(dataset) if max_scenes is None else min(max_scenes, len(dataset))
    frames_all, plans, modes = [], [], []
    det_gt, det_pred, trk_scenes = [], [], []
    mot_pred, mot_traj = [], []
    map_pred = []
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=sum(dataset.lengths[:n_scenes]), desc="eval-openloop", file=sys.stderr,
                   dynamic_ncols=True)
    with torch.no_grad():
        for s in range(n_scenes):
            model.reset_memory()
            scene_pairs = []
            for frame in dataset.scene(s):
                inputs, _ = frames_to_batch([frame], (cfg.image_width, cfg.image_height), cfg.ego_status_dim,
                                            device)
                out = model(**inputs)
                frames_all.append(frame)
                plans.append(out["plan"][0].detach().cpu().numpy().astype(np.float64))
                group = int(out["command"][0]) * cfg.plan_modes
                modes.append(out["plan_modes"][0, group:group + cfg.plan_modes].cpu().numpy().astype(float))
                gt = _gt_boxes(frame)
                det_gt.append(gt)
                det_pred.append(_pred_boxes(out, tracked_only=False))
                scene_pairs.append((gt, _pred_boxes(out, tracked_only=True)))
                mot_pred.append(det_pred[-1])
                mot_traj.append(out["motion"][0].detach().cpu().numpy().astype(np.float64))
                map_pred.append(_pred_map(out))
                if bar is not None:
                    bar.update(1)
            trk_scenes.append(scene_pairs)
    if bar is not None:
        bar.close()
    infer_s = time.perf_counter() - t0
    result: dict = {"checkpoint": str(checkpoint),
                    "data": str(data) if isinstance(data, (str, Path)) else [str(d) for d in data],
                    "scenes": n_scenes,
                    "frames": len(frames_all), "inference_s": infer_s,
                    "heads": list(model.heads.config.names) if model.heads is not None else [],
                    "swerve_keep_margin": model.heads.keep_margin if swerve is not None else None,
                    "checkpoint_meta": {k: meta.get(k) for k in ("stage", "step", "steps", "ablations",
                                                                 "partial")}}
    result.update(planning_metrics(frames_all, plans, modes))
    result.update(detection_metrics(det_gt, det_pred))
    result.update(tracking_metrics(trk_scenes))
    valid = [np.asarray(f.gt_future_valid, bool) for f in frames_all]
    result.update(motion_metrics(det_gt, [f.gt_future for f in frames_all], valid, mot_pred, mot_traj,
                                 MOTION_SCORE_THRESHOLD))
    x0, y0, x1, y1 = cfg.map_range
    result.update(map_metrics([f.map_polylines for f in frames_all], [f.map_classes for f in frames_all],
                              [m[0] for m in map_pred], [m[1] for m in map_pred], [m[2] for m in map_pred],
                              (x0, y0, x1, y1)))
    result["eval_s"] = time.perf_counter() - t0
    return result
