"""The swerve head (bridgead.heads.swerve): shifted candidate paths, road-boundary
features, labels from the expert's future, the keep margin, and the head in the stage."""

import pytest
import torch
from model_rig import model_inputs

from bridgead.heads.config import HeadsConfig
from bridgead.heads.inputs import HeadInputs
from bridgead.heads.loading import ModelWithHeads
from bridgead.heads.path_frame import AgentEncoder, drive_along, path_coordinates
from bridgead.heads.stage import PlanHeads
from bridgead.heads.swerve import (
    KEEP_INDEX,
    SWERVE_OFFSETS_M,
    SwerveHead,
    boundary_features,
    choose,
    offset_paths,
)
from bridgead.model.bridgead import BridgeAD
from bridgead.model.config import get_config
from bridgead.training.head_losses import swerve_labels


def _straight(speed: float = 12.0, steps: int = 6) -> torch.Tensor:
    """(1, T, 2) a path along +x at `speed` m/s, 0.5 s steps."""
    x = torch.arange(1, steps + 1, dtype=torch.float32) * speed * 0.5
    return torch.stack([x, torch.zeros_like(x)], dim=-1)[None]


def test_candidates_are_the_path_shifted_sideways_by_each_offset_once_past_the_evasive_length():
    path = _straight(12.0)
    cand = offset_paths(path, torch.tensor([12.0]))                       # (1, C, T, 2)
    assert cand.shape == (1, len(SWERVE_OFFSETS_M), 6, 2)
    assert torch.equal(cand[0, KEEP_INDEX], path[0])
    # evasive length 2.1 s x 12 m/s = 25.2 m: the waypoints at 30 and 36 m are fully shifted
    for i, offset in enumerate(SWERVE_OFFSETS_M):
        assert torch.allclose(cand[0, i, 4:, 1], torch.full((2,), offset), atol=1e-5)
        assert torch.allclose(cand[0, i, :, 0], path[0, :, 0])   # sideways only
    # the shift grows monotonically from the ego (no jump at the first waypoint)
    left = cand[0, -1, :, 1]
    assert bool((left[1:] >= left[:-1]).all()) and 0.0 < float(left[0]) < 0.5


def test_on_a_bend_the_shift_is_perpendicular_to_the_path_and_a_standing_path_is_not_shifted():
    radius = 40.0
    angles = torch.arange(1, 7, dtype=torch.float32) * 6.0 / radius      # 6 m steps round a left bend
    path = torch.stack([radius * torch.sin(angles), radius * (1 - torch.cos(angles))], dim=-1)[None]
    cand = offset_paths(path, torch.tensor([12.0]))
    _, d = path_coordinates(cand[:, :, None, -1], path)                   # the last waypoints' side distances
    assert torch.allclose(d[0, :, 0], torch.tensor(SWERVE_OFFSETS_M), atol=0.05)
    still = torch.zeros(1, 6, 2)
    assert torch.equal(offset_paths(still, torch.tensor([0.0]))[0, 0], still[0])


def _kerb(y: float) -> tuple[torch.Tensor, torch.Tensor]:
    """A road boundary along y (map_points (1, 1, P, 2), map_boundary (1, 1))."""
    xs = torch.linspace(-10.0, 50.0, 10)
    return torch.stack([xs, torch.full_like(xs, y)], dim=-1)[None, None], torch.ones(1, 1)


def test_boundary_features_say_which_candidates_cross_a_predicted_kerb():
    cand = offset_paths(_straight(12.0), torch.tensor([12.0]))
    points, boundary = _kerb(-2.5)                                       # a kerb 2.5 m to the right
    crossed, near = boundary_features(cand, points, boundary)[0].unbind(-1)
    right = [i for i, o in enumerate(SWERVE_OFFSETS_M) if o < -2.5]
    assert [i for i in range(len(SWERVE_OFFSETS_M)) if crossed[i] > 0] == right
    assert float(near[KEEP_INDEX]) == pytest.approx(2.5 / 5.0, abs=1e-5)
    # a polyline the map head does not call a boundary is not one
    assert not boundary_features(cand, points, torch.full((1, 1), 0.1))[..., 0].any()
    # no polylines at all: nothing crossed, the distance at its clip
    empty = boundary_features(cand, torch.zeros(1, 0, 10, 2), torch.zeros(1, 0))
    assert not empty[..., 0].any() and torch.all(empty[..., 1] == 1.0)


def test_labels_name_the_candidate_the_expert_drives_and_keep_the_path_when_it_brakes():
    path = _straight(12.0)
    cand = offset_paths(path, torch.tensor([12.0]))
    valid = torch.ones(1, 6, dtype=torch.bool)
    right = cand[:, SWERVE_OFFSETS_M.index(-3.5)].clone()
    label, weight = swerve_labels(cand, right, valid)
    assert int(label) == SWERVE_OFFSETS_M.index(-3.5) and float(weight) == 1.0
    braking = _straight(2.0)                                              # straight on, slowly: near the ego
    label, _ = swerve_labels(cand, braking, valid)
    assert int(label) == KEEP_INDEX
    _, weight = swerve_labels(cand, right, torch.tensor([[True] * 5 + [False]]))
    assert float(weight) == 0.0                                          # an incomplete future: no weight


def _head_inputs(n: int = 3) -> HeadInputs:
    g = torch.Generator().manual_seed(0)
    return HeadInputs(path=_straight(12.0), speed=torch.tensor([12.0]), command=torch.tensor([2]),
                      agent_xy=torch.randn(1, n, 2, generator=g) * 10,
                      agent_future=torch.randn(1, n, 6, 2, generator=g),
                      agent_velocity=torch.zeros(1, n, 2), agent_size=torch.ones(1, n, 2),
                      confidence=torch.full((1, n), 0.5), classes=torch.zeros(1, n, dtype=torch.long),
                      map_points=_kerb(-5.25)[0], map_boundary=torch.ones(1, 1))


def _head() -> SwerveHead:
    return SwerveHead(AgentEncoder(6, 6, 3), 16)


def _favour(head: SwerveHead, index: int) -> None:
    """Set the head so that it always scores candidate `index` highest (through its one-hot)."""
    with torch.no_grad():
        head.out[0].weight.zero_()
        head.out[0].bias.zero_()
        head.out[0].weight[0, head.out[0].in_features - 2 - len(head.offsets) + index] = 1.0
        head.out[-1].weight.zero_()
        head.out[-1].weight[0, 0] = 1.0


def test_an_untrained_head_keeps_the_mode_s_path_and_a_trained_one_moves_it():
    head = _head()
    inputs = _head_inputs()
    chosen, shift = head(inputs)
    assert torch.equal(chosen, inputs.path) and float(shift) == 0.0
    _favour(head, 0)
    chosen, shift = head(inputs)
    assert float(shift) == SWERVE_OFFSETS_M[0]
    assert torch.allclose(chosen, offset_paths(inputs.path, inputs.speed)[:, 0])
    # no detected agents at all still gives a choice
    empty = _head_inputs(n=0)
    assert head(empty)[0].shape == (1, 6, 2)
    with pytest.raises(ValueError, match="reads the predicted map"):
        head(inputs.replace(map_points=None))


def test_a_shift_is_taken_only_when_it_beats_the_mode_s_own_path_by_the_keep_margin():
    logits = torch.zeros(3, len(SWERVE_OFFSETS_M))
    logits[0, 0] = 1.0                      # a shift 1.0 above keep
    logits[1, 4] = 0.4                      # a shift 0.4 above keep
    logits[2, KEEP_INDEX] = 2.0             # keep is the highest
    assert choose(logits).tolist() == [0, 4, KEEP_INDEX]
    assert choose(logits, 0.5).tolist() == [0, KEEP_INDEX, KEEP_INDEX]
    assert choose(logits, 1.0).tolist() == [KEEP_INDEX] * 3          # equal to the margin: keep
    logits[2, 1] = 1.5                      # a shift 0.5 below keep
    assert choose(logits, -0.6).tolist() == [0, 4, 1]                 # a negative margin favours shifts
    # inside the head: the favoured shift's lead over the mode's own path decides
    inputs = _head_inputs()
    head = _head()
    _favour(head, 0)
    logits = head.scored(inputs)[1][0].detach()
    lead = float(logits[0] - logits[KEEP_INDEX])
    assert lead > 0
    assert float(head(inputs, 0.9 * lead)[1]) == SWERVE_OFFSETS_M[0]
    chosen, shift = head(inputs, 1.1 * lead)
    assert float(shift) == 0.0 and torch.equal(chosen, inputs.path)
    # the stage's margin: the heads config's default, or the run's
    cfg = get_config("cpu")
    heads = HeadsConfig(speed=True, swerve=True, swerve_keep_margin=1.5)
    assert PlanHeads(heads, cfg).keep_margin == 1.5
    assert PlanHeads(heads, cfg, keep_margin=-0.5).keep_margin == -0.5


@pytest.mark.parametrize("margin", [float("-inf"), float("inf"), float("nan")])
def test_a_keep_margin_must_be_finite(margin):
    with pytest.raises(ValueError, match="swerve_keep_margin"):
        HeadsConfig(speed=True, swerve=True, swerve_keep_margin=margin).validate()


def test_the_model_drives_the_shifted_path_its_swerve_head_chooses():
    cfg = get_config("cpu")
    torch.manual_seed(0)
    model = ModelWithHeads(BridgeAD(cfg), PlanHeads(HeadsConfig(speed=True, swerve=True), cfg)).eval()
    inputs = model_inputs(cfg, batch=2, speed=10.0)
    with torch.no_grad():
        out = model(**inputs)
    assert torch.equal(out["plan_lateral_offset"], torch.zeros(2))        # untrained: the mode's path
    left = len(SWERVE_OFFSETS_M) - 1
    _favour(model.heads.swerve, left)
    model.reset_memory()
    with torch.no_grad():
        out = model(**inputs)
    assert torch.equal(out["plan_lateral_offset"], torch.full((2,), SWERVE_OFFSETS_M[left]))
    shifted = offset_paths(out["plan_path"], inputs["ego_status"][:, 0])[:, left]
    assert torch.allclose(out["plan"], drive_along(shifted, out["plan_progress"]), atol=1e-4)
    chosen = out["plan_modes"][torch.arange(2), out["plan_mode_index"]]
    assert torch.allclose(out["plan_path"], chosen)                       # plan_path stays the mode's


def test_the_swerve_head_needs_the_speed_head():
    with pytest.raises(ValueError, match="the swerve head needs the speed head"):
        HeadsConfig(swerve=True).validate()
