"""Clearance-aware planning scores: footprint centres, agent occupancy, the score term."""

import math

import pytest
import torch
from model_rig import model_inputs, one_torch_thread  # noqa: F401

from bridgead.model.bridgead import BridgeAD
from bridgead.model.clearance import (
    EGO_CENTRE_AHEAD_M,
    SCALES_M,
    ClearanceBrake,
    ClearanceScore,
    agent_occupancy,
    footprint_centres,
    mode_occupancy,
)
from bridgead.model.config import get_config

T = 6


def test_footprint_centres_sit_ahead_along_the_path_and_keep_the_heading_when_stopped():
    straight = torch.stack([torch.arange(1, T + 1, dtype=torch.float32) * 5.0, torch.zeros(T)], dim=-1)
    assert torch.allclose(footprint_centres(straight), straight + torch.tensor([EGO_CENTRE_AHEAD_M, 0.0]))
    # Driving along +y, then standing still: the centre stays ahead along +y.
    north = torch.tensor([[0.0, 2.0], [0.0, 4.0], [0.0, 4.0], [0.0, 4.0], [0.0, 4.0], [0.0, 4.0]])
    centres = footprint_centres(north)
    assert torch.allclose(centres, north + torch.tensor([0.0, EGO_CENTRE_AHEAD_M]))
    # Never moving: the ego's own +x axis.
    still = torch.zeros(T, 2)
    assert torch.allclose(footprint_centres(still), torch.tensor([EGO_CENTRE_AHEAD_M, 0.0]).expand(T, 2))


def test_agent_occupancy_is_the_largest_confidence_weighted_kernel():
    ego = torch.zeros(1, 1, T, 2)
    agents = torch.zeros(1, 2, T, 2)
    agents[0, 1] = torch.tensor([3.0, 4.0])                     # 5 m away at every step
    occ = agent_occupancy(ego, agents, torch.tensor([[0.5, 1.0]]))
    assert occ.shape == (1, 1, T, len(SCALES_M))
    want = [max(0.5, math.exp(-25.0 / (2 * s * s))) for s in SCALES_M]
    assert torch.allclose(occ[0, 0, 0], torch.tensor(want), atol=1e-6)
    # Many weak detections do not add up to one confident one.
    crowd = torch.zeros(1, 50, T, 2)
    assert float(agent_occupancy(ego, crowd, torch.full((1, 50), 0.1)).max()) == pytest.approx(0.1)
    assert float(agent_occupancy(ego, agents, torch.zeros(1, 2)).abs().max()) == 0.0


def _scene(b: int = 1, n: int = 3, m: int = 2):
    """A car stopped 12 m ahead (agent 0) and two far-away agents; mode 0 drives through
    the car at 10 m/s, mode 1 stops 5 m short of it. The plan requires grad."""
    through = torch.stack([torch.arange(1, T + 1, dtype=torch.float32) * 5.0, torch.zeros(T)], dim=-1)
    stop = torch.stack([torch.tensor([4.0, 6.0, 6.5, 6.5, 6.5, 6.5]), torch.zeros(T)], dim=-1)
    plan = torch.stack([through, stop])[None].repeat(b, 1, 1, 1)                      # (B, 2, T, 2)
    xy = torch.tensor([[12.0, 0.0], [80.0, 40.0], [-60.0, -30.0]])[None].repeat(b, 1, 1)
    motion = torch.zeros(b, n, m, 12, 2)
    scores = torch.zeros(b, n, m)
    confidence = torch.tensor([[0.9, 0.8, 0.7]]).repeat(b, 1)
    plan.requires_grad_(True)
    return plan, xy, motion, scores, confidence


def test_clearance_score_starts_at_zero_and_learns_from_detached_geometry():
    torch.manual_seed(0)
    head = ClearanceScore(T, 16)
    plan, xy, motion, scores, confidence = _scene()
    occupancy = mode_occupancy(plan, xy, motion, scores, confidence, None)
    assert occupancy.shape == (1, 2, T, len(SCALES_M)) and not occupancy.requires_grad   # detached
    touching = occupancy[0, :, :, 0].max(dim=-1).values                      # smallest scale, closest step
    assert float(touching[0]) > 0.5 > 0.05 > float(touching[1])               # through the car vs short of it
    assert float(head(occupancy).detach().abs().max()) == 0.0
    torch.nn.init.normal_(head.net[-1].weight)
    out = head(occupancy)
    assert out.shape == (1, 2) and float((out[0, 0] - out[0, 1]).abs()) > 1e-3   # the car matters
    # Hidden (not top-k) or zero-confidence agents change nothing.
    hidden = torch.tensor([[False, True, True]])
    far_only = mode_occupancy(plan, xy, motion, scores, confidence, hidden)
    no_car = mode_occupancy(plan, xy, motion, scores, confidence * torch.tensor([[0.0, 1.0, 1.0]]), None)
    assert torch.allclose(far_only, no_car, atol=1e-6)
    # The agent's most likely predicted mode is the one that counts: moving it 40 m aside
    # in the best mode is the same as removing it.
    motion[0, 0, 1, :, 1] = 40.0
    scores[0, 0, 1] = 5.0
    assert torch.allclose(mode_occupancy(plan, xy, motion, scores, confidence, None), no_car, atol=1e-4)


def test_clearance_brake_starts_near_identity_and_shortens_progress_along_the_mode():
    torch.manual_seed(0)
    brake = ClearanceBrake(T, 16)
    plan, xy, motion, scores, confidence = _scene()
    occupancy = mode_occupancy(plan, xy, motion, scores, confidence, None)
    speed = torch.tensor([10.0])
    start = brake(plan, occupancy, speed)
    assert torch.allclose(start, plan, rtol=3e-3)                             # about unchanged at first
    start.sum().backward()
    assert plan.grad is not None                                              # waypoints still train
    with torch.no_grad():
        brake.net[-1].bias.fill_(math.log(math.expm1(math.log(2.0))))         # softplus(z) = ln 2: f = 0.5
        half = brake(plan, occupancy, speed)
        brake.net[-1].bias.fill_(40.0)                                        # f ~ 0: standing still
        stop = brake(plan, occupancy, speed)
    assert torch.allclose(half, 0.5 * plan.detach(), atol=1e-5)               # same direction, half progress
    assert float(stop.abs().max()) < 1e-6
    # Learned from the geometry: with weights, a mode running into the car is braked
    # differently from one that stops short of it.
    torch.nn.init.normal_(brake.net[-1].weight)
    with torch.no_grad():
        brake.net[-1].bias.fill_(0.0)
        out = brake(plan, occupancy, speed)
    ratio = out[0, :, -1, 0] / plan.detach()[0, :, -1, 0]
    assert bool(((ratio > 0) & (ratio <= 1)).all()) and float((ratio[0] - ratio[1]).abs()) > 1e-3


def test_model_with_the_clearance_options_runs_and_matches_a_model_without_them_until_trained():
    cfg = get_config("cpu").replace(plan_clearance_score=True, plan_clearance_brake=True)
    torch.manual_seed(0)
    model = BridgeAD(cfg).eval()
    plain = BridgeAD(cfg.replace(plan_clearance_score=False, plan_clearance_brake=False)).eval()
    missing = plain.load_state_dict(model.state_dict(), strict=False)
    assert {k.split(".")[0] for k in missing.unexpected_keys} == {"clearance", "brake"}
    inputs = model_inputs(cfg, batch=2, speed=10.0)
    with torch.no_grad():
        a, b = model(**inputs), plain(**inputs)
    assert a["plan_scores"].shape == (2, cfg.num_plan_queries)
    assert torch.allclose(a["plan_scores"], b["plan_scores"], atol=1e-6)      # zero-initialised term
    assert torch.allclose(a["plan_modes"], b["plan_modes"], rtol=3e-3, atol=1e-4)
    with torch.no_grad():
        model.clearance.net[-1].bias.fill_(1.0)
        model.brake.net[-1].bias.fill_(40.0)
        model.reset_memory()
        changed = model(**inputs)
    assert not torch.allclose(changed["plan_scores"], b["plan_scores"], atol=1e-3)
    assert float(changed["plan"].abs().max()) < 1e-3                          # braked to a standstill
