"""Tracking AMOTA, AMOTP and IDS as the nuScenes tracking benchmark defines them.

Source: Weng et al., "AB3DMOT" (IROS 2020) for AMOTA/MOTAR, adopted by the nuScenes
tracking challenge (devkit eval/tracking: algo.py, mot.py), re-implemented here:
- Per class and scene, CLEAR-MOT matching by 2D centre distance with threshold 2 m:
  a ground-truth object keeps its previous track if that track is still within the
  threshold, the rest are assigned by the Hungarian algorithm; an identity switch (IDS)
  is a ground-truth object matched to a different track than at its previous match.
- Score thresholds are chosen so that recall reaches 40 values evenly spaced in
  [0.1, 1]; at a threshold whose achieved recall is r, with P ground-truth objects,
  MOTAR = max(0, 1 - (IDS + FP + FN - (1 - r) P) / (r P)) (the devkit's motar()).
  AMOTA = mean over the 40 recall values of MOTAR; AMOTP = mean over them of the mean
  distance of matched pairs (MOTP). A recall value the tracker never reaches scores
  MOTAR 0 and MOTP 2 m (the threshold), as in the devkit.
- IDS is reported at the threshold with the highest MOTA, summed over classes;
  AMOTA and AMOTP are averaged over the classes present in the ground truth.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from bridgead.evaluation.detection import CLASS_RANGE_M, FrameBoxes
from bridgead.interface import ACTOR_CLASSES

MATCH_DIST = 2.0
NUM_RECALL = 40
MIN_RECALL = 0.1


def _clear_mot(scenes: list[list[tuple[FrameBoxes, FrameBoxes]]], cls: int, score_th: float) -> dict:
    """CLEAR-MOT counts over all scenes for one class at one score threshold."""
    tp = fp = fn = ids = 0
    dist_sum = 0.0
    for frames in scenes:
        last_match: dict[int, int] = {}          # gt id -> track id at its last match
        for gt, pred in frames:
            rng = CLASS_RANGE_M[ACTOR_CLASSES[cls]]
            gi = np.nonzero((gt.classes == cls) & (np.linalg.norm(gt.boxes[:, :2], axis=1) <= rng))[0]
            pi = np.nonzero((pred.classes == cls) & (pred.scores >= score_th)
                            & (np.linalg.norm(pred.boxes[:, :2], axis=1) <= rng))[0]
            d = np.linalg.norm(gt.boxes[gi, None, :2] - pred.boxes[None, pi, :2], axis=2) \
                if len(gi) and len(pi) else np.zeros((len(gi), len(pi)))
            matched_g, matched_p = set(), set()
            pairs = []
            # Keep continuing tracks first (CLEAR MOT's correspondence rule).
            track_col = {int(pred.ids[p]): c for c, p in enumerate(pi)}
            for r, g in enumerate(gi):
                tid = last_match.get(int(gt.ids[g]))
                c = track_col.get(tid) if tid is not None else None
                if c is not None and c not in matched_p and d[r, c] <= MATCH_DIST:
                    matched_g.add(r)
                    matched_p.add(c)
                    pairs.append((r, c))
            rows = [r for r in range(len(gi)) if r not in matched_g]
            cols = [c for c in range(len(pi)) if c not in matched_p]
            if rows and cols:
                sub = d[np.ix_(rows, cols)]
                cost = np.where(sub <= MATCH_DIST, sub, 1e6)
                rr, cc = linear_sum_assignment(cost)
                for r, c in zip(rr, cc, strict=True):
                    if cost[r, c] < 1e6:
                        pairs.append((rows[r], cols[c]))
                        matched_g.add(rows[r])
                        matched_p.add(cols[c])
            for r, c in pairs:
                gid, tid = int(gt.ids[gi[r]]), int(pred.ids[pi[c]])
                if gid in last_match and last_match[gid] != tid:
                    ids += 1
                last_match[gid] = tid
                dist_sum += float(d[r, c])
            tp += len(pairs)
            fp += len(pi) - len(pairs)
            fn += len(gi) - len(pairs)
    return {"tp": tp, "fp": fp, "fn": fn, "ids": ids, "motp": dist_sum / tp if tp else MATCH_DIST}


def _recall_thresholds(scenes, cls: int, n_gt: int) -> list[float | None]:
    """Score threshold reaching each of the NUM_RECALL recall values (None: unreachable)."""
    scores = sorted({float(s) for frames in scenes for _, p in frames for s in p.scores[p.classes == cls]},
                    reverse=True)
    targets = np.linspace(MIN_RECALL, 1.0, NUM_RECALL)
    # Recall as a function of threshold, from CLEAR matches at a coarse grid of thresholds.
    grid = scores if len(scores) <= 60 else [scores[int(i)] for i in np.linspace(0, len(scores) - 1, 60)]
    recalls = [(_clear_mot(scenes, cls, th)["tp"] / n_gt, th) for th in grid]
    out: list[float | None] = []
    for r in targets:
        reach = [th for rec, th in recalls if rec >= r - 1e-9]
        out.append(max(reach) if reach else None)
    return out


def tracking_metrics(scenes: list[list[tuple[FrameBoxes, FrameBoxes]]]) -> dict[str, float]:
    """scenes: per scene, per frame, (ground truth, tracked predictions with ids)."""
    amota, amotp, ids_total, classes = [], [], 0, 0
    for cls, _ in enumerate(ACTOR_CLASSES):
        n_gt = sum(int(((g.classes == cls) & (np.linalg.norm(g.boxes[:, :2], axis=1)
                                              <= CLASS_RANGE_M[ACTOR_CLASSES[cls]])).sum())
                   for frames in scenes for g, _ in frames)
        if n_gt == 0:
            continue
        classes += 1
        motar, motp, best_mota, best_ids = [], [], -np.inf, 0
        for th in _recall_thresholds(scenes, cls, n_gt):
            if th is None:
                motar.append(0.0)
                motp.append(MATCH_DIST)
                continue
            m = _clear_mot(scenes, cls, th)
            # The devkit's motar(): recall is the one achieved at this threshold.
            rec = m["tp"] / n_gt
            motar.append(max(0.0, 1.0 - (m["ids"] + m["fp"] + m["fn"] - (1 - rec) * n_gt) / (rec * n_gt))
                         if rec > 0 else 0.0)
            motp.append(m["motp"])
            mota = 1.0 - (m["ids"] + m["fp"] + m["fn"]) / n_gt
            if mota > best_mota:
                best_mota, best_ids = mota, m["ids"]
        amota.append(float(np.mean(motar)))
        amotp.append(float(np.mean(motp)))
        ids_total += best_ids
    if not classes:
        return {"track_amota": float("nan"), "track_amotp": float("nan"), "track_ids": 0}
    return {"track_amota": float(np.mean(amota)), "track_amotp": float(np.mean(amotp)),
            "track_ids": int(ids_total)}
