"""The speed and gate heads, the path frame they share (coordinates, retiming) and the stage."""

import pytest
import torch
import torch.nn.functional as F
from model_rig import model_inputs

from bridgead.heads.config import HeadsConfig
from bridgead.heads.gate import STOP_GAP_M, GateHead, standing_stop_distance
from bridgead.heads.inputs import HeadInputs, from_model_output
from bridgead.heads.loading import ModelWithHeads
from bridgead.heads.path_frame import AgentEncoder, arc_lengths, drive_along, path_coordinates, retime
from bridgead.heads.speed import SpeedHead
from bridgead.heads.stage import PlanHeads
from bridgead.model.bridgead import BridgeAD
from bridgead.model.config import get_config
from bridgead.training.head_losses import gate_labels, progress_loss

T = 6


def _straight(speed: float = 10.0, b: int = 1) -> torch.Tensor:
    x = torch.arange(1, T + 1, dtype=torch.float32) * 0.5 * speed
    return torch.stack([x, torch.zeros(T)], dim=-1)[None].repeat(b, 1, 1)              # (B, T, 2)


def _left_turn() -> torch.Tensor:
    """5 m straight on, then 5 m up along +y: an L-shaped path of 10 m (2 m per step)."""
    return torch.tensor([[[2.0, 0.0], [4.0, 0.0], [5.0, 1.0], [5.0, 3.0], [5.0, 5.0], [5.0, 7.0]]])


def test_path_coordinates_measure_along_and_beside_the_path_and_past_its_end():
    path = _straight()                                                                 # 5 ... 30 m along +x
    points = torch.tensor([[[[12.0, 1.5], [12.0, -2.0], [50.0, 0.5], [-3.0, 0.0]]]])   # (1, 1, 4, 2)
    s, d = path_coordinates(points, path)
    assert s.shape == d.shape == (1, 1, 4)
    assert torch.allclose(s[0, 0], torch.tensor([12.0, 12.0, 50.0, 0.0]), atol=1e-5)  # past the end: extended
    assert torch.allclose(d[0, 0, :3], torch.tensor([1.5, -2.0, 0.5]), atol=1e-5)      # left positive
    # Along a turn the distance follows the path, not the straight line.
    s, d = path_coordinates(torch.tensor([[[[4.0, 5.0]]]]), _left_turn())
    assert float(s) == pytest.approx(4.0 + 2 ** 0.5 + 4.0, abs=1e-4)                   # beside (5, 5)
    assert float(d) == pytest.approx(1.0, abs=1e-4)                                    # left of the +y leg
    # A standing ego's path (all waypoints at the origin) points straight ahead.
    s, d = path_coordinates(torch.tensor([[[[8.0, -1.0]]]]), torch.zeros(1, T, 2))
    assert float(s) == pytest.approx(8.0) and float(d) == pytest.approx(-1.0)


def test_retime_keeps_the_path_and_moves_along_it():
    path = _left_turn()
    full = arc_lengths(path)
    assert torch.allclose(retime(path, full), path, atol=1e-5)                         # its own progress
    half = retime(path, 0.5 * full)
    s, d = path_coordinates(half[:, None], path)
    assert torch.allclose(d, torch.zeros_like(d), atol=1e-5)                           # still on the path
    assert torch.allclose(s[0, 0], 0.5 * full[0], atol=1e-4)
    assert float(retime(path, torch.zeros(1, T)).abs().max()) == 0.0                   # a stop at the origin
    beyond = retime(path, full + 10.0)                                                 # never past the end
    assert torch.allclose(beyond, path[:, -1:].expand_as(path), atol=1e-5)


def _agents(b: int = 1):
    """A car stopped 15 m ahead in the lane (agent 0) and one 40 m to the side (agent 1)."""
    xy = torch.tensor([[15.0, 0.0], [10.0, 40.0]])[None].repeat(b, 1, 1)
    future = xy[:, :, None].repeat(1, 1, T, 1)
    return dict(agent_xy=xy, agent_future=future, agent_velocity=torch.zeros(b, 2, 2),
                agent_size=torch.tensor([4.5, 1.9]).expand(b, 2, 2),
                confidence=torch.tensor([[0.9, 0.8]]).repeat(b, 1),
                classes=torch.zeros(b, 2, dtype=torch.long))


def _inputs(path: torch.Tensor, speed: torch.Tensor, command: torch.Tensor, **changes) -> HeadInputs:
    return HeadInputs(path=path, speed=speed, command=command, **{**_agents(), **changes})


def _untrained(head_class: type, track_velocity: bool = False
               ) -> tuple[torch.nn.Module, torch.Tensor, torch.Tensor, torch.Tensor]:
    """A fresh head (seed 0) and the scene of the learning tests: a path at 10 m/s, the
    ego's speed and the straight-on command."""
    torch.manual_seed(0)
    return (head_class(AgentEncoder(T, 6, 3, track_velocity), 16), _straight(10.0), torch.tensor([10.0]),
            torch.tensor([2]))


def test_head_learns_to_stop_for_an_agent_in_the_path():
    head, path, speed, command = _untrained(SpeedHead)
    start = head(_inputs(path, speed, command))
    assert start.shape == (1, T)
    assert torch.allclose(start, arc_lengths(path), atol=1e-4)        # untrained: the path's own distances
    # Fit it to stop short of the stopped car when it is in the lane, to drive on when only
    # the far agent is visible: the same head must tell the two scenes apart.
    stop_target = torch.tensor([[4.0, 7.0, 8.5, 9.0, 9.0, 9.0]])
    drive_target = arc_lengths(path)
    hidden_car = torch.tensor([[False, True]])
    opt = torch.optim.Adam(head.parameters(), lr=1e-2)
    for _ in range(300):
        with_car = head(_inputs(path, speed, command))
        without = head(_inputs(path, speed, command, agent_valid=hidden_car))
        loss = (with_car - stop_target).abs().mean() + (without - drive_target).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        stop = head(_inputs(path, speed, command))
        drive = head(_inputs(path, speed, command, agent_valid=hidden_car))
        nobody = head(_inputs(path, speed, command, agent_valid=torch.zeros(1, 2, dtype=torch.bool)))
    assert float(stop[0, -1]) < 11.0 and float(drive[0, -1]) > 27.0
    assert bool((torch.diff(stop) >= 0).all())                                         # never backwards
    assert torch.isfinite(nobody).all()
    # Driven along the path: the stop is the path's first 9 m, a longer distance goes on
    # straight past the path's end.
    assert torch.allclose(arc_lengths(drive_along(path, stop)), stop, atol=1e-4)
    farther = drive_along(path, arc_lengths(path) + 5.0)
    assert torch.allclose(farther, path + torch.tensor([5.0, 0.0]), atol=1e-4)
    turn = _left_turn()
    past = drive_along(turn, arc_lengths(turn) + 3.0)[0, -1]                 # 3 m on along +y
    assert torch.allclose(past, turn[0, -1] + torch.tensor([0.0, 3.0]), atol=1e-4)


def _with_heads(cfg, **heads) -> ModelWithHeads:
    torch.manual_seed(0)
    return ModelWithHeads(BridgeAD(cfg), PlanHeads(HeadsConfig(**heads, hidden=cfg.embed_dims), cfg)).eval()


def test_the_speed_head_retimes_the_chosen_mode_and_the_model_alone_plans_the_mode():
    cfg = get_config("cpu")
    model = _with_heads(cfg, speed=True)
    inputs = model_inputs(cfg, batch=2, speed=10.0)
    with torch.no_grad():
        out = model(**inputs)
        model.model.reset_memory()
        plain = model.model(**inputs)
    path, progress = out["plan_path"], out["plan_progress"]
    assert progress.shape == (2, cfg.t_plan)
    assert torch.allclose(out["plan"], drive_along(path, progress), atol=1e-5)
    chosen = out["plan_modes"][torch.arange(2), out["plan_mode_index"]]
    assert torch.equal(path, chosen) and torch.equal(plain["plan"], chosen)            # shape from the mode
    assert out["plan_progress_limit"] is None and out["plan_lateral_offset"] is None
    assert "plan_progress" not in plain                                                # the paper's outputs


def test_with_the_gate_head_the_plan_drives_at_the_lesser_distance():
    cfg = get_config("cpu")
    model = _with_heads(cfg, speed=True, gate=True)
    inputs = model_inputs(cfg, batch=2, speed=10.0)
    with torch.no_grad():                      # no agent blocks: the speed head's timing
        model.heads.gate.agent[-1].bias.fill_(-10.0)
        out = model(**inputs)
    assert torch.equal(out["plan_progress"], out["plan_progress_speed"])
    assert torch.isinf(out["plan_progress_limit"]).all()
    with torch.no_grad():                      # every agent now blocks: the ego stops short of the nearest
        model.heads.gate.agent[-1].bias.fill_(10.0)
        model.reset_memory()
        out = model(**inputs)
    speed, limit = out["plan_progress_speed"], out["plan_progress_limit"]
    assert torch.equal(out["plan_progress"], torch.minimum(speed, limit))
    assert bool((limit < float("inf")).all())
    assert torch.allclose(out["plan"], drive_along(out["plan_path"], out["plan_progress"]), atol=1e-5)
    with pytest.raises(ValueError, match="the gate head needs the speed head"):
        HeadsConfig(gate=True).validate()
    with pytest.raises(ValueError, match="needs the speed head"):
        PlanHeads(HeadsConfig(), cfg)


def test_progress_loss_counts_steps_only_while_every_earlier_step_is_valid():
    progress = torch.tensor([[5.0, 10.0, 15.0, 20.0, 25.0, 30.0]])
    expert = arc_lengths(_straight(10.0))
    assert float(progress_loss(progress, expert, torch.ones(1, T, dtype=torch.bool))) == 0.0
    late = progress.clone()
    late[0, 3:] += 10.0                                        # wrong only from step 3 on
    broken = torch.tensor([[True, True, False, True, True, True]])
    assert float(progress_loss(late, expert, broken)) == 0.0   # steps 3-5 follow an invalid step
    assert float(progress_loss(late, expert, torch.ones(1, T, dtype=torch.bool))) == pytest.approx(4.75)


def test_head_inputs_keep_the_attended_agents_with_their_most_likely_paths():
    b, n, m = 2, 4, 3
    boxes = torch.zeros(b, n, 9)
    boxes[..., 0] = torch.arange(n, dtype=torch.float32) * 10.0             # agent i at x = 10 i
    boxes[..., 7] = 1.0
    offsets = torch.zeros(b, n, m, 12, 2)
    offsets[:, :, 1, :, 1] = 2.0                                             # mode 1 drifts 2 m left
    scores = torch.zeros(b, n, m)
    scores[:, :, 1] = 1.0
    valid = torch.tensor([[True, False, True, False], [False, True, False, True]])
    out = {"plan": _straight(10.0, b=b), "command": torch.full((b,), 2), "boxes": boxes,
           "motion_offsets": offsets, "motion_scores": scores, "box_scores": torch.rand(b, n),
           "box_classes": torch.zeros(b, n, dtype=torch.long),
           "map": [{"points": torch.zeros(b, 3, 5, 2), "cls": torch.zeros(b, 3, 3)}]}
    inputs = from_model_output(out, torch.full((b,), 10.0), valid)
    assert inputs.agent_xy.shape == (b, 2, 2) and inputs.agent_future.shape == (b, 2, T, 2)
    assert inputs.agent_xy[:, :, 0].tolist() == [[0.0, 20.0], [10.0, 30.0]]
    assert torch.allclose(inputs.agent_future[..., 1], torch.full((b, 2, T), 2.0))
    assert inputs.map_boundary.shape == (b, 3) and inputs.agent_valid is None
    assert not any(v.requires_grad for v in vars(inputs).values() if isinstance(v, torch.Tensor))
    every = from_model_output({k: (v[:1] if isinstance(v, torch.Tensor) else v) for k, v in out.items()},
                              torch.ones(1), None)
    assert every.agent_xy.shape == (1, n, 2)                                 # no mask: all agents


def test_with_tracked_velocities_the_gate_head_tells_an_oncoming_car_from_a_leading_one():
    # Two scenes the box velocity cannot separate (both say +9 m/s, moving away): in one the
    # car is really coming head-on (tracked -8 m/s) and blocks, in the other it leads
    # (tracked +9 m/s) and does not.
    head, path, speed, command = _untrained(GateHead, track_velocity=True)
    scene = {"agent_velocity": torch.tensor([[[9.0, 0.0], [0.0, 0.0]]]),
             "agent_tracked": torch.ones(1, 2, dtype=torch.bool)}
    oncoming = _inputs(path, speed, command, **scene,
                       agent_track_velocity=torch.tensor([[[-8.0, 0.0], [0.0, 0.0]]]))
    leading = _inputs(path, speed, command, **scene,
                      agent_track_velocity=torch.tensor([[[9.0, 0.0], [0.0, 0.0]]]))
    with pytest.raises(ValueError, match="displacement velocities"):
        head(_inputs(path, speed, command))
    opt = torch.optim.Adam(head.parameters(), lr=1e-2)
    for _ in range(100):
        loss = (F.binary_cross_entropy_with_logits(head.logits(oncoming)[:, 0], torch.ones(1))
                + F.binary_cross_entropy_with_logits(head.logits(leading)[:, 0], torch.zeros(1)))
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        assert float(head(oncoming)[0, -1]) < 10.0
        assert torch.isinf(head(leading)).all()


def test_the_stage_with_tracked_velocities_gives_them_to_the_heads():
    cfg = get_config("cpu")
    model = _with_heads(cfg, speed=True, gate=True, track_velocity=True)
    seen = []
    model.heads.speed.register_forward_hook(lambda _m, args, _o: seen.append(args[0]))
    with torch.no_grad():
        model.heads.gate.agent[-1].bias.fill_(-10.0)               # nothing blocks
        for frame in range(2):                                     # the second frame has tracks
            out = model(**model_inputs(cfg, batch=2, frame=frame, speed=10.0))
            assert torch.isfinite(out["plan"]).all()
            # untrained: the path's own timing
            assert torch.allclose(out["plan_progress"], arc_lengths(out["plan_path"]), atol=1e-3)
    assert seen[0].agent_tracked is not None and not bool(seen[0].agent_tracked.any())
    # the model's reset clears the heads' last frame too
    model.reset_memory()
    assert model.heads.displacement.state is None
    with pytest.raises(ValueError, match="track_velocity is a feature of the heads"):
        HeadsConfig(track_velocity=True).validate()


def test_gate_head_learns_which_agent_blocks_and_stops_short_of_it():
    head, path, speed, command = _untrained(GateHead)
    stop = standing_stop_distance(path, _agents()["agent_xy"], _agents()["agent_size"])
    # the car 15 m ahead, 4.5 m long: its near end at 12.75 m; the ego's front 3.65 m ahead of the axle
    assert float(stop[0, 0]) == pytest.approx(15.0 - 2.25 - 3.65 - STOP_GAP_M, abs=1e-4)
    labels = torch.tensor([[1.0, 0.0]])                   # the car in the lane blocks, the far one does not
    opt = torch.optim.Adam(head.parameters(), lr=1e-2)
    for _ in range(100):
        loss = F.binary_cross_entropy_with_logits(head.logits(_inputs(path, speed, command)), labels)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        limit = head(_inputs(path, speed, command))
        far_only = torch.tensor([[False, True]])
        alone = head(_inputs(path, speed, command, agent_valid=far_only))
    assert limit.shape == (1, T) and torch.allclose(limit, stop[:, :1].expand(1, T))
    assert torch.isinf(alone).all()                       # only the far agent: nothing blocks


def test_gate_labels_mark_the_agent_that_explains_a_binding_cap_and_the_false_blockers():
    expert = torch.tensor([[5.0, 10.0, 15.0, 20.0, 25.0, 30.0]]).repeat(2, 1)
    capped = expert.clone()
    capped[0] = torch.tensor([5.0, 8.0, 8.0, 8.0, 8.0, 8.0])      # frame 0: held at 8 m by a car
    valid = torch.ones(2, T, dtype=torch.bool)
    stop = torch.tensor([[8.5, 40.0, 2.0], [8.5, 40.0, 29.0]])   # the car, one far, one near or at the end
    labels, weights = gate_labels(stop, capped, expert, valid)
    assert labels.tolist() == [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    # frame 0: the car explains the cap, the far agent is beyond it (no weight), the near one
    # (2 m) would stop the ego short of the cap (a false blocker); frame 1 (nothing binds): the
    # agent that would stop the ego at 8.5 m is a false blocker, the others let it get where
    # the expert got
    assert weights.tolist() == [[1.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
