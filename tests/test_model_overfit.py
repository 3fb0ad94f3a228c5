"""A tiny overfit: on two synthetic frames the total loss (all four tasks) falls by a large factor."""

import torch
from model_rig import model_inputs

from bridgead.model.bridgead import BridgeAD
from bridgead.model.config import get_config

STEPS = 60      # optimiser steps (40 sufficed before the cpu config's top-k objects; det_reg then 5.3)
CFG = get_config("cpu", image_height=64, image_width=128, num_queries=16, num_temp_instances=8,
                 num_map_queries=8, num_det_layers=2, num_map_layers=1)


def targets(frame: int) -> dict:
    """Two cars ahead driving at 5 m/s, a lane divider, the ego driving straight at 10 m/s."""
    shift = 10.0 * 0.5 * frame - 5.0 * 0.5 * frame       # ego and cars both move forward
    boxes = torch.tensor([[15.0 - shift, 2.0, 0.8, 4.5, 1.9, 1.6, 0.0, -5.0, 0.0],
                          [30.0 - shift, -3.5, 0.8, 4.0, 1.8, 1.5, 0.1, -5.0, 0.0]])
    t = torch.arange(1, 13, dtype=torch.float32)[:, None] * 0.5
    future = boxes[:, None, :2] + t[None] * torch.tensor([-5.0, 0.0])
    line = torch.tensor([[0.0, 1.75], [20.0, 1.75], [40.0, 1.75]])
    ego = torch.arange(1, 7, dtype=torch.float32)[:, None] * torch.tensor([5.0, 0.0])
    return {"gt_boxes": [boxes], "gt_classes": [torch.tensor([0, 1])], "gt_ids": [torch.tensor([1, 2])],
            "gt_future": [future], "gt_future_valid": [torch.ones(2, 12, dtype=torch.bool)],
            "gt_map": [[line]], "gt_map_classes": [torch.tensor([0])],
            "ego_future": ego[None], "ego_future_valid": torch.ones(1, 6, dtype=torch.bool)}


def test_total_loss_falls_by_a_large_factor():
    torch.manual_seed(0)
    model = BridgeAD(CFG).train()
    optimizer = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=1e-3)
    frames = [(model_inputs(CFG, frame=f, seed=1), targets(f)) for f in range(2)]
    history = []
    for _ in range(STEPS):
        model.reset_memory()
        optimizer.zero_grad()
        total = 0.0
        for inputs, tgt in frames:
            losses = model.loss(model(**inputs), tgt)
            losses["total"].backward()
            total += float(losses["total"].detach())
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        optimizer.step()
        history.append(total)
    first, last = history[0], min(history[-5:])
    assert last < first / 8, (first, last, history[::10])
    # every task learned, not just one
    model.eval()
    model.reset_memory()
    with torch.no_grad():
        model(**frames[0][0])
        losses = model.loss(model(**frames[1][0]), frames[1][1])
    assert float(losses["plan_reg"]) < 2.0 and float(losses["map_reg"]) < 0.1
    assert float(losses["det_reg"]) < 5.0
