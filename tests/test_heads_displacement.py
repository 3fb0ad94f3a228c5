"""Displacement velocities: agents matched to the previous frame's, ego motion removed."""

import math

import pytest
import torch
from model_rig import model_inputs

from bridgead.heads.config import HeadsConfig
from bridgead.heads.displacement import GATE_M, DisplacementTracker, displacement_velocity
from bridgead.heads.loading import ModelWithHeads
from bridgead.heads.stage import PlanHeads
from bridgead.model.bridgead import BridgeAD
from bridgead.model.config import get_config


def pose(x: float, y: float, yaw: float) -> torch.Tensor:
    p = torch.eye(4, dtype=torch.float64)
    p[:2, :2] = torch.tensor([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    p[0, 3], p[1, 3] = x, y
    return p[None]


def test_a_head_on_car_read_backwards_by_its_box_moves_towards_the_ego():
    # The ego drives 6 m in 0.5 s; a car 40 m ahead is detected 10 m nearer: it moved 4 m
    # towards the ego (-8 m/s) although its box says +9 m/s. A parked car 10 m ahead on the
    # right is detected 6 m nearer: standing still.
    tracker = DisplacementTracker()
    box = torch.tensor([[[9.0, 0.0], [0.0, 0.0]]])
    first_v, first_m = tracker(torch.tensor([[[40.0, 0.0], [10.0, -3.5]]]), box, pose(0, 0, 0),
                               torch.tensor([0.0]))
    assert not first_m.any() and torch.equal(first_v, box)                      # nothing to match yet
    velocity, matched = tracker(torch.tensor([[[4.0, -3.5], [30.0, 0.0]]]), box[:, [1, 0]],
                                pose(6, 0, 0), torch.tensor([0.5]))
    assert matched.all()
    assert velocity[0].tolist() == [pytest.approx([0.0, 0.0], abs=1e-6), pytest.approx([-8.0, 0.0], abs=1e-6)]


def test_the_ego_turning_on_the_spot_moves_nothing():
    xy = torch.tensor([[[10.0, 0.0]]])
    # turned 90 degrees left: the car ahead is now on the right, where it is detected
    velocity, matched = displacement_velocity(torch.tensor([[[0.0, -10.0]]]), torch.ones(1, 1, 2), xy,
                                              torch.linalg.inv(pose(0, 0, math.pi / 2)), torch.tensor([0.5]),
                                              torch.tensor([True]))
    assert bool(matched[0, 0]) and velocity[0, 0].tolist() == pytest.approx([0.0, 0.0], abs=1e-6)


def test_nothing_within_the_gate_or_no_previous_frame_keeps_the_box_velocity():
    box = torch.tensor([[[3.0, 1.0]]])
    beyond = torch.tensor([[[30.0 + GATE_M + 0.1, 0.0]]])
    far = displacement_velocity(beyond, box, torch.tensor([[[30.0, 0.0]]]), torch.eye(4)[None],
                                torch.tensor([0.5]), torch.tensor([True]))
    unknown = displacement_velocity(torch.tensor([[[30.0, 0.0]]]), box, torch.tensor([[[30.0, 0.0]]]),
                                    torch.eye(4)[None], torch.tensor([0.5]), torch.tensor([False]))
    for velocity, matched in (far, unknown):
        assert not matched.any() and torch.equal(velocity, box)


def test_a_reset_stream_starts_again_and_the_other_goes_on():
    tracker = DisplacementTracker()
    xy, box = torch.tensor([[[20.0, 0.0]], [[20.0, 0.0]]]), torch.zeros(2, 1, 2)
    poses = torch.cat([pose(0, 0, 0), pose(0, 0, 0)])
    tracker(xy, box, poses, torch.tensor([0.0, 0.0]))
    tracker.reset(torch.tensor([True, False]))
    _, matched = tracker(xy, box, poses, torch.tensor([0.5, 0.5]))
    assert matched[:, 0].tolist() == [False, True]
    tracker.reset()
    assert tracker.state is None


def test_the_stage_gives_its_heads_displacement_velocities_from_the_second_frame():
    cfg = get_config("cpu")
    torch.manual_seed(0)
    heads = PlanHeads(HeadsConfig(speed=True, gate=True, track_velocity=True), cfg)
    model = ModelWithHeads(BridgeAD(cfg), heads).eval()
    seen = []
    heads.gate.register_forward_hook(lambda _m, args, _o: seen.append(args[0].agent_tracked.clone()))
    with torch.no_grad():
        for frame in range(2):
            out = model(**model_inputs(cfg, batch=2, frame=frame))
            assert torch.isfinite(out["plan"]).all()
        model.reset_memory()
        model(**model_inputs(cfg, batch=2, frame=0))
    assert seen[0].shape == (2, cfg.agent_topk)
    assert not seen[0].any() and not seen[2].any()                     # a stream's first frame
    assert seen[1].any()                                               # the same scene 0.5 s on
