"""Checkpoint round trip (weights_only readable) and clear errors on mismatches."""

import pytest
import torch
from model_rig import model_inputs, observation

import bridgead.adapter as adapter_module
from bridgead.adapter import BridgeADPlanner
from bridgead.model.backbone import ResNet, load_torchvision_resnet
from bridgead.model.bridgead import BridgeAD
from bridgead.model.checkpoint import load_checkpoint, save_checkpoint
from bridgead.model.config import apply_ablation, get_config

CFG = get_config("cpu", image_height=64, image_width=128)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    torch.manual_seed(3)
    model = BridgeAD(CFG).eval()
    path = save_checkpoint(tmp_path_factory.mktemp("ckpt") / "m.pt", model, {"steps": 7, "note": "test"})
    return model, path


def test_round_trip_gives_identical_outputs(saved):
    model, path = saved
    raw = torch.load(path, weights_only=True)
    assert raw["config"]["name"] == "cpu" and raw["meta"]["steps"] == 7
    loaded, meta = load_checkpoint(path, CFG)
    assert meta == {"steps": 7, "note": "test"}
    assert loaded.config == CFG
    with torch.no_grad():
        for frame in range(2):
            x = model_inputs(CFG, frame=frame)
            a, b = model(**x), loaded(**x)
            assert torch.equal(a["plan"], b["plan"]) and torch.equal(a["boxes"], b["boxes"])


def test_config_mismatch_names_the_fields(saved):
    _, path = saved
    with pytest.raises(ValueError, match="his_mot: expected False"):
        load_checkpoint(path, apply_ablation(CFG, "no_hismot"))
    with pytest.raises(ValueError, match="image_height"):
        load_checkpoint(path, get_config("cpu"))
    with pytest.raises(ValueError, match="embed_dims"):
        BridgeADPlanner(checkpoint=path, config="paper")


def test_adapter_runs_an_ablation_checkpoint_under_its_base_config_name(tmp_path):
    cfg = apply_ablation(get_config("cpu"), "no_mot2plan")
    path = save_checkpoint(tmp_path / "abl.pt", BridgeAD(cfg), {})
    planner = BridgeADPlanner(checkpoint=path, config="cpu")
    assert planner.config.mot2plan is False
    with pytest.raises(ValueError, match="mot2plan: expected True"):
        BridgeADPlanner(checkpoint=path, config=get_config("cpu"))
    with pytest.raises(ValueError, match="his_mot: expected False"):
        BridgeADPlanner(checkpoint=path, config="cpu", ablation="no_hismot")


def test_adapter_runs_a_checkpoint_with_other_planning_options_under_the_cpu_name(tmp_path):
    cfg = get_config("cpu").replace(plan_cruise_prior=False, agent_topk=5)
    path = save_checkpoint(tmp_path / "variant.pt", BridgeAD(cfg), {})
    planner = BridgeADPlanner(checkpoint=path, config="cpu")
    assert not planner.config.plan_cruise_prior and planner.config.agent_topk == 5
    with pytest.raises(ValueError, match="agent_topk: expected 10"):
        BridgeADPlanner(checkpoint=path, config=get_config("cpu"))       # a config object must match
    sized = save_checkpoint(tmp_path / "sized.pt", BridgeAD(cfg.replace(plan_modes=4)), {})
    with pytest.raises(ValueError, match="plan_modes"):
        BridgeADPlanner(checkpoint=sized, config="cpu")                  # sizes must match


def test_tampered_or_foreign_files_are_rejected(saved, tmp_path):
    model, path = saved
    raw = torch.load(path, weights_only=True)
    del raw["model"]["planning.head.step.0.weight"]
    raw["model"]["encoder.fpn.lateral.0.weight"] = torch.zeros(1, 1, 1, 1)
    torch.save(raw, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match=r"missing \['planning.head.step.0.weight'\].*wrong shape"):
        load_checkpoint(tmp_path / "bad.pt")
    torch.save({"weights": 1}, tmp_path / "foreign.pt")
    with pytest.raises(ValueError, match="not a BridgeAD checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable"):
        load_checkpoint(tmp_path / "junk.pt")
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "absent.pt")


def test_adapter_refuses_random_weights_unless_asked(monkeypatch, tmp_path, saved):
    monkeypatch.setattr(adapter_module, "DEFAULT_CHECKPOINT", tmp_path / "bridgead_cpu.pt")
    with pytest.raises(ValueError, match="no BridgeAD checkpoint given and no shipped default"):
        BridgeADPlanner()
    planner = BridgeADPlanner(allow_random_init=True)
    assert planner.metadata["random_init"]
    # a shipped default is picked up when present
    _, path = saved
    (tmp_path / "bridgead_cpu.pt").write_bytes(path.read_bytes())
    planner = BridgeADPlanner(config=None)
    assert planner.checkpoint == tmp_path / "bridgead_cpu.pt" and planner.config == CFG
    plan = planner.plan(observation(0))
    plan.validate()


def test_torchvision_resnet_state_dict_loads():
    # torchvision's resnet18 layout: the names and shapes of its state dict
    net = ResNet("basic", (2, 2, 2, 2), (64, 128, 256, 512), 64)
    state = {k: torch.randn_like(v) if v.is_floating_point() else v for k, v in net.state_dict().items()}
    state["fc.weight"], state["fc.bias"] = torch.zeros(1000, 512), torch.zeros(1000)
    other = ResNet("basic", (2, 2, 2, 2), (64, 128, 256, 512), 64)
    load_torchvision_resnet(other, state)
    assert torch.equal(other.layer3[1].conv2.weight, state["layer3.1.conv2.weight"])
    with pytest.raises(ValueError, match="does not match"):
        load_torchvision_resnet(ResNet("basic", (1, 1, 1, 1), (16, 32, 64, 96), 16), state)


def test_backbone_names_and_shapes_follow_torchvision():
    # a few entries of torchvision's resnet18 / resnet50 state dicts (stride on the 3x3 conv)
    net18 = ResNet("basic", (2, 2, 2, 2), (64, 128, 256, 512), 64)
    r18 = {k: tuple(v.shape) for k, v in net18.state_dict().items()}
    assert r18["conv1.weight"] == (64, 3, 7, 7)
    assert r18["layer2.0.downsample.0.weight"] == (128, 64, 1, 1)
    assert "layer1.0.downsample.0.weight" not in r18
    paper = get_config("paper")
    r50 = ResNet(paper.backbone_block, paper.backbone_layers, paper.backbone_widths,
                 paper.stem_width).state_dict()
    assert tuple(r50["layer1.0.downsample.0.weight"].shape) == (256, 64, 1, 1)
    assert tuple(r50["layer2.0.conv2.weight"].shape) == (128, 128, 3, 3)
    assert tuple(r50["layer4.2.conv3.weight"].shape) == (2048, 512, 1, 1)
    assert "layer4.2.bn3.num_batches_tracked" in r50 and len(r50) == 320 - 2   # torchvision's 320 less fc


# --- the heads in the checkpoint: the new layout, and the one conversion from version 1 ------
def _with_heads(cfg, seed: int = 4):
    from bridgead.heads.config import HeadsConfig
    from bridgead.heads.stage import PlanHeads

    torch.manual_seed(seed)
    heads = PlanHeads(HeadsConfig(speed=True, gate=True, swerve=True, track_velocity=True,
                                  hidden=cfg.embed_dims, swerve_keep_margin=0.25), cfg)
    with torch.no_grad():
        for p in heads.parameters():                  # no zero last layers: every head acts
            p.add_(0.05 * torch.randn_like(p))
    return BridgeAD(cfg).eval(), heads.eval()


def test_a_model_with_heads_round_trips_in_the_new_layout(tmp_path):
    from bridgead.heads.loading import ModelWithHeads, load_model_with_heads, save_model_with_heads
    from bridgead.model.checkpoint import VERSION

    model, heads = _with_heads(CFG)
    path = save_model_with_heads(tmp_path / "heads.pt", model, heads, {"note": "heads"})
    raw = torch.load(path, weights_only=True)
    assert raw["version"] == VERSION == 2 and raw["heads"]["config"]["swerve"] is True
    assert not any(k.startswith(("speed", "gate", "swerve")) for k in raw["model"])
    assert not any(k.startswith("plan_s") for k in raw["config"])
    loaded, meta = load_model_with_heads(path, CFG)
    assert meta == {"note": "heads"} and loaded.heads.config == heads.config
    assert loaded.heads.keep_margin == 0.25
    original = ModelWithHeads(model, heads)
    with torch.no_grad():
        for frame in range(2):
            x = model_inputs(CFG, frame=frame)
            a, b = original(**x), loaded(**x)
            assert torch.equal(a["plan"], b["plan"]) and torch.equal(a["plan_path"], b["plan_path"])
    # the paper's model alone from the same file: load_checkpoint, or heads "none"
    assert load_checkpoint(path, CFG)[0].state_dict().keys() == model.state_dict().keys()
    assert load_model_with_heads(path, CFG, heads="none")[0].heads is None
    partial = load_model_with_heads(path, CFG, heads=["speed"])[0].heads
    assert partial.gate is None and partial.swerve is None and partial.speed is not None


def _v1_record(tmp_path, name: str, **old_fields) -> str:
    """The shipped version-1 checkpoint's dict with some of its old fields changed, saved."""
    from bridgead.adapter import DEFAULT_CHECKPOINT

    raw = torch.load(DEFAULT_CHECKPOINT, weights_only=True)
    raw["config"].update(old_fields)
    path = tmp_path / name
    torch.save(raw, path)
    return path


def test_the_shipped_version_1_checkpoint_loads_through_the_conversion():
    from bridgead.adapter import DEFAULT_CHECKPOINT
    from bridgead.heads.loading import checkpoint_heads
    from bridgead.model.checkpoint import read_checkpoint

    assert torch.load(DEFAULT_CHECKPOINT, weights_only=True)["version"] == 1       # the file stays as shipped
    data = read_checkpoint(DEFAULT_CHECKPOINT)
    assert data["version"] == 2
    assert not any(k.startswith(("plan_speed", "plan_swerve", "plan_clearance", "plan_score", "plan_limit",
                                 "plan_head")) for k in data["config"])
    assert "plan_speed" not in data["config"]["loss_weights"]
    heads = checkpoint_heads(data, "shipped")
    assert heads.names == ("speed", "gate", "swerve") and heads.track_velocity
    assert heads.swerve_keep_margin == 2.0 and heads.hidden == data["config"]["embed_dims"]
    assert {k.split(".")[0] for k in data["heads"]["state"]} == {"speed", "gate", "swerve"}
    assert not any(k.startswith(("speed_profile", "swerve")) for k in data["model"])


@pytest.mark.parametrize("fields, named", [
    ({"plan_clearance_brake": True}, "the clearance brake"),
    ({"plan_clearance_score": True}, "the clearance score"),
    ({"plan_limit_gate": False}, "the limit head"),
    ({"plan_score_loss": "soft"}, "'soft' plan-score loss"),
])
def test_a_version_1_checkpoint_of_a_deleted_experiment_is_refused_by_name(tmp_path, fields, named):
    from bridgead.heads.loading import load_model_with_heads

    path = _v1_record(tmp_path, "old.pt", **fields)
    with pytest.raises(ValueError, match=f"{named}.*deleted after commit fc8d675"):
        load_model_with_heads(path)
    with pytest.raises(ValueError, match=named):
        load_checkpoint(path)
