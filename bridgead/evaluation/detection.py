"""Detection mAP and NDS as the nuScenes detection benchmark defines them.

Source: Caesar et al., "nuScenes: A multimodal dataset for autonomous driving" (CVPR
2020), Sec. 4.1, and the devkit's detection evaluation (algo.py: accumulate, calc_ap,
calc_tp), re-implemented here on the simulator's classes:
- Matching: per class, predictions sorted by score are greedily matched to the nearest
  unmatched ground-truth box by 2D centre distance; thresholds D = {0.5, 1, 2, 4} m.
- AP: precision interpolated on 101 recall points; the part with recall <= 0.1 and
  precision <= 0.1 is removed and the rest normalised (min_recall = min_precision = 0.1).
  mAP = mean over classes and thresholds.
- TP errors, at the 2 m threshold, on matched pairs: ATE (2D centre distance, m), ASE
  (1 - IoU after aligning centre and orientation), AOE (smallest yaw difference, rad),
  AVE (2D velocity error, m/s). Each is the mean of its cumulative-mean curve over
  the recall range [0.1, max recall]; a class that never reaches recall 0.1 gets 1.
- NDS = (5 mAP + sum over TP errors of (1 - min(1, mTP))) / (5 + number of TP errors).
  The simulator has no attributes, so AAE is undefined and left out (nuScenes likewise
  leaves out errors that are undefined for a class): 4 TP errors, denominator 9.
- Ranges: ground truth and predictions farther than the class's nuScenes evaluation
  range (50 m vehicles, 40 m pedestrians, motorcycles and cyclists) are dropped; at most
  500 predictions per frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bridgead.evaluation.boxes import scale_iou, yaw_difference
from bridgead.interface import ACTOR_CLASSES

DIST_THRESHOLDS = (0.5, 1.0, 2.0, 4.0)
TP_THRESHOLD = 2.0
MIN_RECALL = 0.1
MIN_PRECISION = 0.1
MAX_BOXES_PER_FRAME = 500
CLASS_RANGE_M = {"car": 50.0, "truck": 50.0, "bus": 50.0, "motorcycle": 40.0, "cyclist": 40.0,
                 "pedestrian": 40.0}
TP_ERRORS = ("ate", "ase", "aoe", "ave")


@dataclass
class FrameBoxes:
    """Boxes of one frame in its ego frame. boxes (N, 9): x, y, z, l, w, h, yaw, vx, vy;
    classes (N,) ACTOR_CLASSES index; scores (N,) (ground truth: ones); ids (N,) track ids."""

    boxes: np.ndarray
    classes: np.ndarray
    scores: np.ndarray
    ids: np.ndarray


def _in_range(fb: FrameBoxes, cls: int) -> np.ndarray:
    rng = CLASS_RANGE_M[ACTOR_CLASSES[cls]]
    return (fb.classes == cls) & (np.linalg.norm(fb.boxes[:, :2], axis=1) <= rng)


def _top_predictions(pred: FrameBoxes) -> FrameBoxes:
    if len(pred.scores) <= MAX_BOXES_PER_FRAME:
        return pred
    keep = np.argsort(-pred.scores, kind="stable")[:MAX_BOXES_PER_FRAME]
    return FrameBoxes(pred.boxes[keep], pred.classes[keep], pred.scores[keep], pred.ids[keep])


def accumulate(gts: list[FrameBoxes], preds: list[FrameBoxes], cls: int, dist_th: float) -> dict | None:
    """Precision/recall and cumulative TP-error curves on 101 recall points; None: no GT."""
    n_gt = sum(int(_in_range(g, cls).sum()) for g in gts)
    if n_gt == 0:
        return None
    cand = []   # (score, frame, pred index)
    for f, p in enumerate(preds):
        for i in np.nonzero(_in_range(p, cls))[0]:
            cand.append((float(p.scores[i]), f, int(i)))
    cand.sort(key=lambda c: -c[0])
    taken = [np.zeros(len(g.classes), bool) for g in gts]
    tp, fp, conf = [], [], []
    errs = {k: [] for k in TP_ERRORS}
    for score, f, i in cand:
        g, box = gts[f], preds[f].boxes[i]
        mask = _in_range(g, cls) & ~taken[f]
        best, best_d = -1, np.inf
        for j in np.nonzero(mask)[0]:
            d = float(np.linalg.norm(g.boxes[j, :2] - box[:2]))
            if d < best_d:
                best, best_d = int(j), d
        if best >= 0 and best_d < dist_th:
            taken[f][best] = True
            tp.append(1)
            fp.append(0)
            gb = g.boxes[best]
            errs["ate"].append(best_d)
            errs["ase"].append(1.0 - scale_iou(gb[3:6], box[3:6]))
            errs["aoe"].append(float(yaw_difference(gb[6], box[6])))
            errs["ave"].append(float(np.linalg.norm(gb[7:9] - box[7:9])))
        else:
            tp.append(0)
            fp.append(1)
            for k in TP_ERRORS:
                errs[k].append(np.nan)
        conf.append(score)
    if not tp or sum(tp) == 0:
        return {"precision": np.zeros(101), "recall": np.linspace(0, 1, 101), "max_recall_ind": 0,
                **{k: np.ones(101) for k in TP_ERRORS}}
    tp_c, fp_c = np.cumsum(tp).astype(float), np.cumsum(fp).astype(float)
    prec, rec = tp_c / (tp_c + fp_c), tp_c / n_gt
    grid = np.linspace(0, 1, 101)
    precision = np.interp(grid, rec, prec, right=0)
    is_tp = np.array(tp, bool)
    curves = {}
    for k in TP_ERRORS:
        vals = np.array(errs[k])[is_tp]
        cum = np.cumsum(vals) / np.arange(1, len(vals) + 1)
        curves[k] = np.interp(grid, rec[is_tp], cum, right=cum[-1])
    max_recall_ind = int(np.nonzero(precision > 0)[0].max()) if (precision > 0).any() else 0
    return {"precision": precision, "recall": grid, "max_recall_ind": max_recall_ind, **curves}


def calc_ap(md: dict) -> float:
    prec = np.copy(md["precision"])[round(100 * MIN_RECALL) + 1:]
    prec -= MIN_PRECISION
    prec[prec < 0] = 0
    return float(np.mean(prec)) / (1.0 - MIN_PRECISION)


def calc_tp(md: dict, name: str) -> float:
    first, last = round(100 * MIN_RECALL) + 1, md["max_recall_ind"]
    if last < first:
        return 1.0
    return float(np.mean(md[name][first:last + 1]))


def detection_metrics(gts: list[FrameBoxes], preds: list[FrameBoxes]) -> dict[str, float]:
    """mAP, NDS, mATE/mASE/mAOE/mAVE and per-class AP over the classes present in the ground truth."""
    preds = [_top_predictions(p) for p in preds]
    aps, tps = {}, {k: [] for k in TP_ERRORS}
    for cls, name in enumerate(ACTOR_CLASSES):
        class_aps = []
        for th in DIST_THRESHOLDS:
            md = accumulate(gts, preds, cls, th)
            if md is None:
                break
            class_aps.append(calc_ap(md))
            if th == TP_THRESHOLD:
                for k in TP_ERRORS:
                    tps[k].append(calc_tp(md, k))
        if class_aps:
            aps[name] = float(np.mean(class_aps))
    if not aps:
        return {"det_map": float("nan"), "det_nds": float("nan"), "det_classes": 0}
    m_ap = float(np.mean(list(aps.values())))
    m_tp = {k: float(np.mean(v)) for k, v in tps.items()}
    nds = (5 * m_ap + sum(1 - min(1.0, v) for v in m_tp.values())) / (5 + len(m_tp))
    out = {"det_map": m_ap, "det_nds": float(nds), "det_classes": len(aps)}
    out.update({f"det_m{k}": v for k, v in m_tp.items()})
    out.update({f"det_ap_{k}": v for k, v in aps.items()})
    return out
