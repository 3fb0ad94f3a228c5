"""Online-mapping AP per class with Chamfer-distance thresholds, as in MapTR.

Source: Liao et al., "MapTR" (ICLR 2023), Sec. 4.1, following HDMapNet/VectorMapNet:
- Ground-truth polylines are clipped to the model's map range; predicted and
  ground-truth polylines are resampled to 100 points evenly spaced along their length.
- Chamfer distance between two polylines: the mean of (mean over predicted points of
  the distance to the nearest ground-truth point) and (the same the other way).
- Per class and threshold tau in {0.5, 1.0, 1.5} m: predictions in descending score
  order; a prediction is a true positive when its nearest ground truth (smallest
  Chamfer distance) is below tau and not yet taken (MapTR's tpfp), else a false
  positive. AP is the area under the precision-recall curve (precision made
  monotone, VOC "area" mode). AP of a class = mean over the
  three thresholds; mAP = mean over classes present in the ground truth.
"""

from __future__ import annotations

import numpy as np

from bridgead.interface import MAP_CLASSES
from bridgead.planar import Bounds as Box
from bridgead.planar import clip_polyline, resample_polyline

THRESHOLDS = (0.5, 1.0, 1.5)
SAMPLE_POINTS = 100


def resample(line: np.ndarray, n: int = SAMPLE_POINTS) -> np.ndarray:
    """(n, 2) points evenly spaced along the polyline (P, 2)."""
    return resample_polyline(line, n)


def chamfer(a: np.ndarray, b: np.ndarray) -> float:
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    return float((d.min(axis=1).mean() + d.min(axis=0).mean()) / 2.0)


def _ap_area(tp: np.ndarray, n_gt: int) -> float:
    if n_gt == 0:
        return float("nan")
    if len(tp) == 0:
        return 0.0
    tp_c = np.cumsum(tp)
    rec = tp_c / n_gt
    prec = tp_c / np.arange(1, len(tp) + 1)
    mrec = np.concatenate([[0.0], rec, [1.0]])
    mpre = np.concatenate([[0.0], prec, [0.0]])
    for i in range(len(mpre) - 2, -1, -1):
        mpre[i] = max(mpre[i], mpre[i + 1])
    idx = np.nonzero(mrec[1:] != mrec[:-1])[0]
    return float(np.sum((mrec[idx + 1] - mrec[idx]) * mpre[idx + 1]))


def map_metrics(gt_lines: list[list[np.ndarray]], gt_classes: list[np.ndarray],
                pred_lines: list[list[np.ndarray]], pred_classes: list[np.ndarray],
                pred_scores: list[np.ndarray], map_range: Box) -> dict[str, float]:
    """Per-class AP and mAP over frames; every array in each frame's ego frame."""
    out: dict[str, float] = {}
    aps = []
    for cls, name in enumerate(MAP_CLASSES):
        gts_f = []
        for lines, classes in zip(gt_lines, gt_classes, strict=True):
            pieces = [p for line, c in zip(lines, classes, strict=True) if c == cls
                      for p in clip_polyline(line, map_range)]
            gts_f.append([resample(p) for p in pieces])
        n_gt = sum(len(g) for g in gts_f)
        if n_gt == 0:
            continue
        cand = []      # (score, frame, sampled line)
        for f, (lines, classes, scores) in enumerate(zip(pred_lines, pred_classes, pred_scores, strict=True)):
            for line, c, s in zip(lines, classes, scores, strict=True):
                if c == cls:
                    cand.append((float(s), f, resample(line)))
        cand.sort(key=lambda c: -c[0])
        dists = [np.array([chamfer(line, g) for g in gts_f[f]]) for _, f, line in cand]
        class_ap = []
        for tau in THRESHOLDS:
            taken = [np.zeros(len(g), bool) for g in gts_f]
            tp = np.zeros(len(cand))
            for k, (_, f, _) in enumerate(cand):
                d = dists[k]
                if len(d) and d.min() < tau and not taken[f][int(d.argmin())]:
                    taken[f][int(d.argmin())] = True
                    tp[k] = 1
            class_ap.append(_ap_area(tp, n_gt))
        out[f"map_ap_{name}"] = float(np.mean(class_ap))
        aps.append(out[f"map_ap_{name}"])
    out["map_map"] = float(np.mean(aps)) if aps else float("nan")
    return out
