"""A synthetic nuScenes-like six-camera rig and model inputs for the model tests (no simulator)."""

from __future__ import annotations

import math

import numpy as np
import torch

from bridgead.interface import CAMERA_NAMES, Command, EgoState, Observation

CAMERA_YAWS_DEG = (0.0, 55.0, -55.0, 180.0, 110.0, -110.0)
# OpenCV camera axes (x right, y down, z forward) expressed in the ego frame (x fwd, y left, z up)
CAM_AXES = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def intrinsics(width: int, height: int, hfov_deg: float = 70.0) -> np.ndarray:
    f = width / 2 / math.tan(math.radians(hfov_deg) / 2)
    return np.array([[f, 0.0, width / 2 - 0.5], [0.0, f, height / 2 - 0.5], [0.0, 0.0, 1.0]])


def cam2ego(yaw_deg: float) -> np.ndarray:
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    pose = np.eye(4)
    pose[:3, :3] = rz @ CAM_AXES
    pose[:3, 3] = [1.0 + 0.5 * c, 0.5 * s, 1.6]
    return pose


def ego2world(x: float, y: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    pose = np.eye(4)
    pose[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    pose[:2, 3] = [x, y]
    return pose


def model_inputs(config, batch: int = 1, frame: int = 0, seed: int = 0, speed: float = 10.0) -> dict:
    """Keyword inputs of BridgeAD.forward for frame `frame` of a straight drive at `speed`."""
    g = torch.Generator().manual_seed(seed * 1000 + frame)
    w, h = config.image_width, config.image_height
    k = torch.as_tensor(intrinsics(w, h), dtype=torch.float32)
    c2e = torch.stack([torch.as_tensor(cam2ego(y), dtype=torch.float32) for y in CAMERA_YAWS_DEG])
    e2w = torch.as_tensor(ego2world(speed * 0.5 * frame), dtype=torch.float32)
    return {
        "images": torch.rand(batch, config.num_cams, 3, h, w, generator=g),
        "intrinsics": k.expand(batch, config.num_cams, 3, 3).clone(),
        "cam2ego": c2e.expand(batch, -1, -1, -1).clone(),
        "ego2world": e2w.expand(batch, 4, 4).clone(),
        "timestamp": torch.full((batch,), 0.5 * frame, dtype=torch.float64),
        "ego_status": torch.tensor([[speed, 0.0, 0.0, 0.0]]).expand(batch, -1).clone(),
        "command": torch.full((batch,), 2, dtype=torch.long),
    }


def observation(frame: int = 0, size: tuple[int, int] = (704, 256), seed: int = 0,
                speed: float = 10.0) -> Observation:
    rng = np.random.default_rng(seed * 1000 + frame)
    w, h = size
    images = {c: rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for c in CAMERA_NAMES}
    calib = {c: (intrinsics(w, h), cam2ego(y)) for c, y in zip(CAMERA_NAMES, CAMERA_YAWS_DEG, strict=True)}
    ego = EgoState(speed=speed, velocity=np.array([speed, 0.0]), acceleration=np.zeros(2), yaw_rate=0.0,
                   canbus=np.zeros(16))
    return Observation(timestamp=0.5 * frame, images=images, calibration=calib,
                       ego2world=ego2world(speed * 0.5 * frame), ego_state=ego,
                       route=np.array([[0.0, 0.0], [100.0, 0.0]]), command=Command.STRAIGHT)
