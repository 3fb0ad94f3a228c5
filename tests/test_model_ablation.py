"""Each ablation switch of the paper removes its module: parameters gone, outputs changed."""

import pytest
import torch
from model_rig import model_inputs

from bridgead.model.bridgead import BridgeAD
from bridgead.model.config import ABLATIONS, apply_ablation, get_config

REMOVED = {
    "no_hismot": ["motion.block.history.", "motion.block.age_embed"],
    "no_hisplan": ["planning.block.history.", "planning.block.age_embed"],
    "no_mot2det": ["mot2det."],
    "no_mot2plan": ["planning.mot2plan.", "planning.ffn."],
    "no_sla": ["motion.block.step_attn.", "planning.block.step_attn."],
    "no_mla": ["motion.block.mode_attn.", "planning.block.mode_attn."],
}
# every instance gets a track id at once, so history by id exists from the second frame on
BASE = get_config("cpu", track_threshold=0.0, image_height=64, image_width=128)


def run_frames(model: BridgeAD, frames: int = 2) -> dict:
    model.eval()
    with torch.no_grad():
        for frame in range(frames):
            out = model(**model_inputs(BASE, frame=frame))
    return out


@pytest.fixture(scope="module")
def full():
    torch.manual_seed(0)
    model = BridgeAD(BASE)
    return model, run_frames(model)


def test_cli_names_are_all_covered():
    assert set(ABLATIONS) == set(REMOVED)
    with pytest.raises(ValueError, match="unknown ablation"):
        apply_ablation(BASE, "no_such_module")


@pytest.mark.parametrize("name", sorted(REMOVED))
def test_ablation_removes_module_and_changes_outputs(full, name):
    model, out = full
    ablated = BridgeAD(apply_ablation(BASE, name))
    full_keys = set(model.state_dict())
    ablated_keys = set(ablated.state_dict())
    assert ablated_keys < full_keys
    gone = full_keys - ablated_keys
    for prefix in REMOVED[name]:
        assert any(k.startswith(prefix) for k in gone), prefix
    assert all(any(k.startswith(p) for p in REMOVED[name]) for k in gone)
    # same weights for everything that remains: the removed module alone changes the result
    ablated.load_state_dict({k: v for k, v in model.state_dict().items() if k in ablated_keys})
    out_ablated = run_frames(ablated)
    key = "boxes" if name == "no_mot2det" else "plan_queries" if name in ("no_hisplan", "no_mot2plan") \
        else "motion_queries"
    assert not torch.allclose(out_ablated[key], out[key], atol=1e-5)


def test_memory_size_and_horizons_are_configuration():
    cfg = get_config("cpu", memory_frames=2, t_m2m=4, t_p2p=2)
    model = BridgeAD(cfg)
    assert model.memory.frames == 2 and model.motion.block.t_hist == 4 and model.planning.block.t_hist == 2
    with pytest.raises(ValueError, match="t_m2m"):
        get_config("cpu", memory_frames=3, t_m2m=10)
    # K = 0: no memory at all, the model still runs
    no_memory = BASE.replace(memory_frames=0)
    model = BridgeAD(no_memory)
    with torch.no_grad():
        for frame in range(2):
            out = model(**model_inputs(no_memory, frame=frame))
    assert model.memory.state is None and torch.isfinite(out["plan"]).all()
