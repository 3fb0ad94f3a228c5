"""Instance bank: propagation by velocity and ego motion, stable track ids across frames."""

import math

import pytest
import torch
from model_rig import model_inputs

from bridgead.model import geometry as geo
from bridgead.model.bridgead import BridgeAD
from bridgead.model.config import get_config

DT = torch.tensor([0.5])


def anchor_at(x, y, yaw, vx, vy):
    a = torch.zeros(1, 1, 11)
    a[..., geo.X], a[..., geo.Y] = x, y
    a[..., geo.LOG_L:geo.LOG_H + 1] = torch.tensor([4.0, 2.0, 1.5]).log()
    a[..., geo.SIN_YAW], a[..., geo.COS_YAW] = math.sin(yaw), math.cos(yaw)
    a[..., geo.VX], a[..., geo.VY] = vx, vy
    return a


def pose(x, y, yaw):
    p = torch.eye(4)
    p[:2, :2] = torch.tensor([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    p[0, 3], p[1, 3] = x, y
    return p[None]


def test_anchor_moves_by_velocity_and_ego_motion():
    prev, cur = pose(0, 0, 0), pose(5, 0, 0)          # ego drove 5 m forward
    moved = geo.transform_anchors(anchor_at(10, 1, 0, 2, 0), geo.relative_pose(prev, cur), DT)
    assert moved[0, 0, geo.X].item() == pytest.approx(10 + 2 * 0.5 - 5)
    assert moved[0, 0, geo.Y].item() == pytest.approx(1)
    # ego turned 90 degrees left at the same place: a car ahead (x = 10) is now on the right (y = -10)
    prev, cur = pose(0, 0, 0), pose(0, 0, math.pi / 2)
    moved = geo.transform_anchors(anchor_at(10, 0, 0, 0, 4), geo.relative_pose(prev, cur), DT)
    assert moved[0, 0, geo.X].item() == pytest.approx(2.0, abs=1e-5)     # its own motion: +2 m in old y
    assert moved[0, 0, geo.Y].item() == pytest.approx(-10.0, abs=1e-5)
    yaw = math.atan2(moved[0, 0, geo.SIN_YAW].item(), moved[0, 0, geo.COS_YAW].item())
    assert yaw == pytest.approx(-math.pi / 2, abs=1e-5)
    assert moved[0, 0, geo.VX].item() == pytest.approx(4.0, abs=1e-5)     # old +y velocity is new +x


def test_track_ids_persist_for_propagated_instances():
    cfg = get_config("cpu", track_threshold=0.0, image_height=64, image_width=128)
    torch.manual_seed(0)
    model = BridgeAD(cfg).eval()
    nt = cfg.num_temp_instances
    with torch.no_grad():
        first = model(**model_inputs(cfg, batch=2, frame=0))
        kept = model.instance_bank.state["ids"].clone()                   # the Nt ids carried over
        second = model(**model_inputs(cfg, batch=2, frame=1))
    ids1, ids2 = first["track_ids"], second["track_ids"]
    assert (ids1 >= 0).all() and (ids2 >= 0).all()
    for b in range(2):
        assert len(set(ids1[b].tolist())) == cfg.num_queries               # unique within a stream
        assert ids2[b, :nt].tolist() == kept[b].tolist()                  # propagated: same ids
        assert set(kept[b].tolist()) <= set(ids1[b].tolist())
        assert min(ids2[b, nt:].tolist()) > max(ids1[b].tolist())         # new instances: fresh ids
        assert len(set(ids2[b].tolist())) == cfg.num_queries


def test_reset_forgets_one_stream():
    cfg = get_config("cpu", track_threshold=0.0, image_height=64, image_width=128)
    torch.manual_seed(0)
    model = BridgeAD(cfg).eval()
    with torch.no_grad():
        model(**model_inputs(cfg, batch=2, frame=0))
        model.reset_memory(torch.tensor([True, False]))
        assert model.instance_bank.state["valid"].tolist() == [False, True]
        assert model.memory.state["valid"][:, 0].tolist() == [False, True]
        model(**model_inputs(cfg, batch=2, frame=1))
    model.reset_memory()
    assert model.instance_bank.state is None and model.memory.state is None
