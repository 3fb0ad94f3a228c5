"""Bad input to the model and the adapter: a ValueError naming the problem."""

import numpy as np
import pytest
import torch
from model_rig import model_inputs, observation

from bridgead.adapter import BridgeADPlanner
from bridgead.model.bridgead import BridgeAD
from bridgead.model.config import get_config

CFG = get_config("cpu", image_height=64, image_width=128)


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return BridgeAD(CFG).eval()


def broken(**changes):
    x = model_inputs(CFG)
    for key, fn in changes.items():
        x[key] = fn(x[key])
    return x


def nan_at(index):
    def f(t):
        t = t.clone()
        t[index] = float("nan")
        return t
    return f


CASES = {
    "five cameras": (dict(images=lambda t: t[:, :5]), "expected 6 cameras"),
    "wrong image size": (dict(images=lambda t: torch.rand(1, 6, 3, 96, 256)), r"images have shape .*expects"),
    "NaN image": (dict(images=nan_at((0, 2, 1, 3, 4))), "images contains NaN"),
    "NaN intrinsics": (dict(intrinsics=nan_at((0, 1, 0, 2))), "intrinsics contains NaN"),
    "NaN cam2ego": (dict(cam2ego=nan_at((0, 4, 1, 3))), "cam2ego contains NaN"),
    "NaN ego2world": (dict(ego2world=nan_at((0, 0, 3))), "ego2world contains NaN"),
    "singular pose": (dict(ego2world=lambda t: t * torch.tensor([1.0, 1.0, 0.0, 1.0])[:, None]),
                      "ego2world is not a rigid pose"),
    "singular camera": (dict(cam2ego=lambda t: t * 0.0 + torch.eye(4) * torch.tensor([1.0, 0.0, 1.0, 1.0])),
                        "cam2ego is not a rigid pose"),
    "8-bit range": (dict(images=lambda t: t * 255.0), r"images must be floats in \[0, 1\]"),
    "bad command": (dict(command=lambda t: t + 5), "command values"),
    "ego status width": (dict(ego_status=lambda t: t[:, :2]), "ego_status has shape"),
    "zero focal length": (dict(intrinsics=lambda t: t * 0.0), "focal length"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_model_rejects(model, case):
    changes, message = CASES[case]
    with pytest.raises(ValueError, match=message):
        model(**broken(**changes))


def test_timestamps_must_increase_and_batch_size_change_needs_reset(model):
    model.reset_memory()
    with torch.no_grad():
        model(**model_inputs(CFG, frame=3))
        with pytest.raises(ValueError, match="did not increase"):
            model(**model_inputs(CFG, frame=3))
        with pytest.raises(ValueError, match="batch size changed"):
            model(**model_inputs(CFG, batch=2, frame=4))
        model.reset_memory()
        model(**model_inputs(CFG, batch=2, frame=4))


def test_adapter_rejects_bad_observations():
    planner = BridgeADPlanner(config=CFG, allow_random_init=True)
    obs = observation(0)
    del obs.images["CAM_BACK"]
    with pytest.raises(ValueError, match="expected exactly"):
        planner.plan(obs)
    obs = observation(0)
    obs.calibration["CAM_FRONT"][0][0, 0] = np.nan
    with pytest.raises(ValueError, match="intrinsics contains NaN"):
        planner.plan(obs)
    obs = observation(0)
    obs.ego2world = np.zeros((4, 4))
    with pytest.raises(ValueError, match="ego2world"):
        planner.plan(obs)
    obs = observation(0)
    obs.images["CAM_FRONT"] = obs.images["CAM_FRONT"][..., :2]
    with pytest.raises(ValueError, match="CAM_FRONT has shape"):
        planner.plan(obs)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_adapter_names_missing_cuda():
    with pytest.raises(ValueError, match="CUDA is not available"):
        BridgeADPlanner(config=CFG, allow_random_init=True, device="cuda")
