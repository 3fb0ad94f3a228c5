"""Motion forecasting: minADE, minFDE, miss rate and EPA (end-to-end prediction accuracy).

Sources: UniAD (Hu et al., CVPR 2023) and SparseDrive's motion evaluation for minADE /
minFDE / MR on detection-matched agents; ViP3D (Gu et al., CVPR 2023) for EPA.
- Matching: per frame and class, predictions with score >= the score threshold are
  greedily matched (highest score first) to the nearest unmatched ground-truth agent
  within 2 m centre distance.
- For a matched pair, with the agent's valid future steps: ADE_k = mean displacement of
  mode k over them, FDE_k = displacement at the last valid one; minADE / minFDE = the
  minimum over the K modes; a miss is minFDE > 2 m. Averages over matched agents.
- EPA = (hits - 0.5 * FP) / N_gt, where a hit is a matched agent whose minFDE <= 2 m,
  FP the unmatched predictions and N_gt the ground-truth agents (ViP3D's alpha = 0.5).
Reported for vehicles (car, truck, bus, motorcycle), VRUs (cyclist, pedestrian) and all.
"""

from __future__ import annotations

import numpy as np

from bridgead.evaluation.detection import FrameBoxes
from bridgead.interface import ACTOR_CLASSES

MATCH_DIST = 2.0
MISS_DIST = 2.0
EPA_ALPHA = 0.5
GROUPS = {"vehicle": ("car", "truck", "bus", "motorcycle"), "vru": ("cyclist", "pedestrian")}


def motion_metrics(gts: list[FrameBoxes], gt_futures: list[np.ndarray], gt_valid: list[np.ndarray],
                   preds: list[FrameBoxes], pred_motion: list[np.ndarray],
                   score_threshold: float) -> dict[str, float]:
    """gt_futures (N, T, 2), gt_valid (N, T); pred_motion (M, K, T, 2), all in each frame's ego frame."""
    out: dict[str, float] = {}
    for group, names in {**GROUPS, "all": ACTOR_CLASSES}.items():
        classes = [ACTOR_CLASSES.index(n) for n in names]
        ade, fde, hits, fps, n_gt = [], [], 0, 0, 0
        for g, gf, gv, p, pm in zip(gts, gt_futures, gt_valid, preds, pred_motion, strict=True):
            for cls in classes:
                gi = np.nonzero((g.classes == cls) & gv.any(axis=1))[0]
                pi = np.nonzero((p.classes == cls) & (p.scores >= score_threshold))[0]
                n_gt += len(gi)
                taken = set()
                for i in pi[np.argsort(-p.scores[pi], kind="stable")]:
                    best, best_d = -1, MATCH_DIST
                    for j in gi:
                        d = float(np.linalg.norm(g.boxes[j, :2] - p.boxes[i, :2]))
                        if j not in taken and d <= best_d:
                            best, best_d = int(j), d
                    if best < 0:
                        fps += 1
                        continue
                    taken.add(best)
                    valid = gv[best]
                    last = int(np.nonzero(valid)[0].max())
                    disp = np.linalg.norm(pm[i][:, :, :] - gf[best][None], axis=2)    # (K, T)
                    ade_k = (disp * valid).sum(axis=1) / valid.sum()
                    fde_k = disp[:, last]
                    ade.append(float(ade_k.min()))
                    fde.append(float(fde_k.min()))
                    hits += int(fde_k.min() <= MISS_DIST)
        prefix = f"motion_{group}_" if group != "all" else "motion_"
        out[prefix + "min_ade"] = float(np.mean(ade)) if ade else float("nan")
        out[prefix + "min_fde"] = float(np.mean(fde)) if fde else float("nan")
        out[prefix + "miss_rate"] = float(np.mean(np.array(fde) > MISS_DIST)) if fde else float("nan")
        out[prefix + "epa"] = (hits - EPA_ALPHA * fps) / n_gt if n_gt else float("nan")
        out[prefix + "matched"] = len(ade)
    return out
