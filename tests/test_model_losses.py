"""Losses: Hungarian matching, focal loss, direction-free map matching, clipping, WTA, stages."""

import math

import pytest
import torch

from bridgead.model import geometry as geo
from bridgead.model.config import get_config
from bridgead.model.losses import BridgeADLoss, clip_polyline, focal_loss, resample_polyline

CFG = get_config("cpu")
N, NM, P = CFG.num_queries, CFG.num_map_queries, CFG.map_points


def outputs(gt_boxes: torch.Tensor, slots: list[int], lines: torch.Tensor | None = None) -> dict:
    """Fake model outputs whose query `slots[j]` predicts gt box j exactly, with confident logits."""
    anchor = torch.zeros(1, N, 11)
    anchor[..., geo.X] = 100.0                       # the other queries sit far away
    anchor[..., geo.COS_YAW] = 1.0
    cls = torch.full((1, N, CFG.num_classes), -8.0)
    for j, slot in enumerate(slots):
        anchor[0, slot] = geo.encode_boxes(gt_boxes[j])
        cls[0, slot, 0] = 8.0
    map_points = torch.zeros(1, NM, P, 2)
    map_cls = torch.full((1, NM, 3), -8.0)
    if lines is not None:
        map_points[0, :len(lines)] = lines
        map_cls[0, :len(lines), 0] = 8.0
    return {"det": [{"anchor": anchor, "cls": cls}], "map": [{"points": map_points, "cls": map_cls}],
            "motion_offsets": torch.zeros(1, N, 6, 12, 2), "motion_scores": torch.zeros(1, N, 6),
            "plan_modes": torch.zeros(1, 18, 6, 2), "plan_scores": torch.zeros(1, 18),
            "command": torch.tensor([2])}


def targets(boxes, lines=None, ego=None) -> dict:
    lines = [] if lines is None else lines
    return {"gt_boxes": [boxes], "gt_classes": [torch.zeros(len(boxes), dtype=torch.long)],
            "gt_ids": [torch.arange(len(boxes))], "gt_future": [torch.zeros(len(boxes), 12, 2)],
            "gt_future_valid": [torch.ones(len(boxes), 12, dtype=torch.bool)],
            "gt_map": [lines], "gt_map_classes": [torch.zeros(len(lines), dtype=torch.long)],
            "ego_future": torch.zeros(1, 6, 2) if ego is None else ego,
            "ego_future_valid": torch.ones(1, 6, dtype=torch.bool)}


BOXES = torch.tensor([[10.0, 2.0, 0.8, 4.5, 1.9, 1.6, 0.3, 1.0, 0.0],
                      [25.0, -3.0, 0.8, 4.0, 1.8, 1.5, 0.0, 0.0, 0.0]])


def test_hungarian_finds_the_matching_queries_wherever_they_are():
    loss = BridgeADLoss(CFG)
    perfect = loss(outputs(BOXES, [17, 3]), targets(BOXES))
    assert float(perfect["det_reg"]) < 1e-4 and float(perfect["det_cls"]) < 1e-3
    swapped = loss(outputs(BOXES.flip(0), [17, 3]), targets(BOXES))     # order of gt does not matter
    assert float(swapped["det_reg"]) < 1e-4
    wrong = loss(outputs(BOXES + torch.tensor([1.0] + [0.0] * 8), [17, 3]), targets(BOXES))
    assert float(wrong["det_reg"]) == pytest.approx(1.0, abs=1e-4)    # 1 m in x on each of 2 boxes / 2


def test_boxes_outside_the_range_are_not_targets():
    loss = BridgeADLoss(CFG)
    far = torch.cat([BOXES, torch.tensor([[500.0, 0.0, 0.8, 4.0, 1.8, 1.5, 0.0, 0.0, 0.0]])])
    assert float(loss(outputs(BOXES, [1, 2]), targets(far))["det_reg"]) < 1e-4


def test_focal_loss_value():
    logit, target = torch.tensor([0.0]), torch.tensor([1.0])
    # p = 0.5: alpha (1 - p)^2 (-log p)
    assert float(focal_loss(logit, target)) == pytest.approx(0.25 * 0.25 * math.log(2))


def test_map_lines_match_in_either_direction_and_are_clipped():
    loss = BridgeADLoss(CFG)
    line = torch.stack([torch.linspace(0, 40, P), torch.full((P,), 1.75)], dim=-1)
    forward = loss(outputs(BOXES, [0, 1], line[None]), targets(BOXES, [line]))
    backward = loss(outputs(BOXES, [0, 1], line.flip(0)[None]), targets(BOXES, [line]))
    assert float(forward["map_reg"]) < 1e-4 and float(backward["map_reg"]) < 1e-4
    # a 200 m line is cut to the map range (x -10 ... 50 for cpu)
    long_line = torch.tensor([[-100.0, 1.75], [100.0, 1.75]])
    pieces = clip_polyline(long_line, CFG.map_range)
    assert len(pieces) == 1
    assert float(pieces[0][:, 0].min()) >= -10.0 and float(pieces[0][:, 0].max()) <= 50.0
    assert float(pieces[0][:, 0].max() - pieces[0][:, 0].min()) > 59.0
    assert clip_polyline(torch.tensor([[100.0, 0.0], [200.0, 0.0]]), CFG.map_range) == []
    pts = resample_polyline(torch.tensor([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]]), 5)
    assert torch.allclose(pts[2], torch.tensor([1.0, 1.0]))         # arc length 2 of 4


def test_winner_takes_all_and_stages():
    loss = BridgeADLoss(CFG)
    ego = torch.arange(1, 7, dtype=torch.float32)[None, :, None] * torch.tensor([5.0, 0.0])
    out = outputs(BOXES, [0, 1])
    out["plan_modes"][0, 14] = ego[0]              # a STRAIGHT mode (12..17) matches exactly
    out["plan_modes"][0, 2] = ego[0]               # a RIGHT mode too, but the command is STRAIGHT
    res = loss(out, targets(BOXES, ego=ego))
    assert float(res["plan_reg"]) < 1e-5
    out["plan_modes"][0, 14] = 0.0
    res = loss(out, targets(BOXES, ego=ego))
    assert float(res["plan_reg"]) > 1.0            # only the commanded group counts
    stage1 = loss(out, targets(BOXES, ego=ego), stage=1)
    assert float(stage1["plan"]) == 0.0 and float(stage1["motion"]) == 0.0
    assert float(stage1["total"]) == pytest.approx(float(stage1["det"] + stage1["map"]))
    assert float(res["total"]) > float(stage1["total"])
    w = CFG.loss_weights
    assert (w.det_reg, w.det_cls, w.map_reg, w.map_cls) == (0.25, 2.0, 10.0, 1.0)
    assert (w.mot_reg, w.mot_cls, w.plan_reg, w.plan_cls) == (0.05, 0.1, 1.0, 0.5)
    with pytest.raises(ValueError, match="stage 3"):
        loss(out, targets(BOXES), stage=3)


def _two_streams(ego: torch.Tensor, offset_m: float) -> tuple[dict, dict]:
    """Outputs and targets of two streams; stream 0 plans the expert's future exactly,
    stream 1 plans it `offset_m` too far ahead at every step (L1 error offset_m per step)."""
    a, b = outputs(BOXES, [0, 1]), outputs(BOXES, [0, 1])
    a["plan_modes"][0, 12:18] = ego[0]
    b["plan_modes"][0, 12:18] = ego[0] + torch.tensor([offset_m, 0.0])

    def cat(x, y):
        if isinstance(x, torch.Tensor):
            return torch.cat([x, y])
        return [{k: torch.cat([u[k], v[k]]) for k in u} for u, v in zip(x, y, strict=True)]

    out = {k: cat(a[k], b[k]) for k in a}
    t = targets(BOXES, ego=ego)
    both = {k: v + v if isinstance(v, list) else torch.cat([v, v]) for k, v in t.items()}
    return out, both


def test_plan_weights_make_the_planning_loss_a_weighted_mean():
    loss = BridgeADLoss(CFG)
    ego = torch.arange(1, 7, dtype=torch.float32)[None, :, None] * torch.tensor([5.0, 0.0])
    out, tgt = _two_streams(ego, offset_m=1.0)
    plain = loss(out, tgt)
    assert float(plain["plan_reg"]) == pytest.approx(0.5, abs=1e-5)      # (0 + 1) / 2
    same = loss(out, tgt | {"plan_weight": torch.tensor([1.0, 1.0])})
    assert float(same["plan_reg"]) == pytest.approx(float(plain["plan_reg"]), abs=1e-6)
    assert float(same["plan_cls"]) == pytest.approx(float(plain["plan_cls"]), rel=1e-5)
    hard = loss(out, tgt | {"plan_weight": torch.tensor([1.0, 3.0])})
    assert float(hard["plan_reg"]) == pytest.approx(0.75, abs=1e-5)      # (1 * 0 + 3 * 1) / 4
    for bad in ([1.0, 0.0], [1.0, float("nan")]):
        with pytest.raises(ValueError, match="plan_weight"):
            loss(out, tgt | {"plan_weight": torch.tensor(bad)})
