"""BridgeADPlanner: the Planner protocol, resizing with K scaled, memory across frames, reset."""

import numpy as np
import pytest
import torch
from model_rig import intrinsics, observation

from bridgead.adapter import BridgeADPlanner
from bridgead.interface import CAMERA_NAMES, Planner
from bridgead.model.config import get_config
from bridgead.model.geometry import scale_intrinsics

CFG = get_config("cpu", image_height=64, image_width=128)


def make(**kw) -> BridgeADPlanner:
    return BridgeADPlanner(config=CFG, allow_random_init=True, seed=5, **kw)


def run(planner: BridgeADPlanner, frames, size=(704, 256)):
    return [planner.plan(observation(f, size=size)) for f in frames]


def test_protocol_and_aux_outputs():
    planner = make(score_threshold=0.0, num_threads=2)
    assert isinstance(planner, Planner) and planner.name == "bridgead" and planner.privileged is False
    planner.reset()
    plan = run(planner, [0, 1])[-1]
    assert torch.get_num_threads() == 2
    plan.validate()
    aux = plan.aux
    n = CFG.num_queries
    assert aux.boxes.shape == (n, 7) and aux.box_scores.shape == (n,) and len(aux.box_classes) == n
    assert aux.track_ids.shape == (n,) and aux.motion.shape == (n, 6, 12, 2)
    assert np.allclose(aux.motion_scores.sum(axis=1), 1.0)
    assert aux.plan_modes.shape == (18, 6, 2) and aux.plan_scores.shape == (18,)
    # command STRAIGHT (NeuroNCAP index 2) selects among modes 12..17, and the trajectory is that mode
    assert 12 <= aux.chosen_mode < 18
    assert np.array_equal(plan.trajectory, aux.plan_modes[aux.chosen_mode])
    assert len(aux.map_polylines) == len(aux.map_classes) == len(aux.map_scores) == CFG.num_map_queries
    assert aux.map_polylines[0].shape == (CFG.map_points, 2)


def test_threshold_filters_aux():
    plan = run(make(score_threshold=0.99), [0])[0]
    assert plan.aux.boxes.shape[1] == 7 and len(plan.aux.box_classes) == plan.aux.boxes.shape[0]
    assert np.all(plan.aux.box_scores >= 0.99)


def test_a_swerve_keep_margin_overrides_the_checkpoint_s_and_needs_a_swerve_head():
    shipped = BridgeADPlanner()
    assert shipped.model.heads.keep_margin == 2.0 == shipped.model.heads.config.swerve_keep_margin
    planner = BridgeADPlanner(swerve_keep_margin=4.0)
    assert planner.model.heads.keep_margin == 4.0
    assert planner.model.heads.config.swerve_keep_margin == 2.0   # a run-time option: config unchanged
    with pytest.raises(ValueError, match="no heads"):
        make(swerve_keep_margin=1.0)
    with pytest.raises(ValueError, match="runs no swerve head"):
        BridgeADPlanner(swerve_keep_margin=1.0, heads=["speed", "gate"])


def test_the_heads_option_chooses_the_heads_that_run():
    assert BridgeADPlanner().model.heads.config.names == ("speed", "gate", "swerve")      # all
    assert BridgeADPlanner(heads="none").model.heads is None
    assert BridgeADPlanner(heads=["speed", "swerve"]).model.heads.config.names == ("speed", "swerve")
    for bad, message in ((["speed", "brake"], "unknown head.*'brake'"), (["gate"], "gate needs speed"),
                         ("some", "heads must be 'all', 'none'"), (["speed", "speed"], "twice")):
        with pytest.raises(ValueError, match=message):
            BridgeADPlanner(heads=bad)
    with pytest.raises(ValueError, match="an untrained model has no heads"):
        make(heads=["speed"])


def test_a_head_the_checkpoint_lacks_is_refused(tmp_path):
    from bridgead.heads.config import HeadsConfig
    from bridgead.heads.loading import save_model_with_heads
    from bridgead.heads.stage import PlanHeads
    from bridgead.model.bridgead import BridgeAD

    cfg = get_config("cpu")
    path = save_model_with_heads(tmp_path / "speed.pt", BridgeAD(cfg),
                                 PlanHeads(HeadsConfig(speed=True, hidden=cfg.embed_dims), cfg))
    assert BridgeADPlanner(checkpoint=path).model.heads.config.names == ("speed",)
    with pytest.raises(ValueError, match=r"speed.pt has no gate head \(it has: speed\)"):
        BridgeADPlanner(checkpoint=path, heads=["speed", "gate"])


def test_reproducible_and_reset_clears_memory():
    a, b = make(), make()
    first = run(a, [0, 1, 2])
    again = run(b, [0, 1, 2])
    for p, q in zip(first, again, strict=True):
        assert np.array_equal(p.trajectory, q.trajectory)
    a.reset()
    after_reset = run(a, [0])[0]
    assert np.array_equal(after_reset.trajectory, first[0].trajectory)
    # the history matters: frame 2 planned with memory differs from frame 2 planned fresh
    a.reset()
    fresh = run(a, [2])[0]
    assert not np.allclose(fresh.trajectory, first[2].trajectory)


def test_images_are_resized_and_k_scaled():
    # an observation already at the model's size skips the resize; both paths must run
    small = run(make(), [0], size=(CFG.image_width, CFG.image_height))[0]
    small.validate()
    x = make().prepare(observation(0, size=(704, 256)))
    assert x[0].shape == (1, 6, 3, CFG.image_height, CFG.image_width)
    assert torch.allclose(x[1][0, 0], torch.as_tensor(scale_intrinsics(intrinsics(704, 256), (704, 256),
                                                                       (128, 64)), dtype=torch.float32))
    assert len(CAMERA_NAMES) == x[0].shape[1]


@pytest.mark.parametrize("point", [(0.3, -0.2, 5.0), (-1.0, 0.5, 12.0)])
def test_scaled_k_projects_to_the_resized_pixel(point):
    k = intrinsics(704, 256)
    ks = scale_intrinsics(k, (704, 256), (128, 64))
    p = np.array(point)
    u, v = (k @ p)[:2] / p[2]
    us, vs = (ks @ p)[:2] / p[2]
    # OpenCV pixel centres: a pixel at u in the source lies at (u + 0.5) * s - 0.5 in the target
    assert us == pytest.approx((u + 0.5) * 128 / 704 - 0.5)
    assert vs == pytest.approx((v + 0.5) * 64 / 256 - 0.5)
