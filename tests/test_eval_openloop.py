"""Open-loop metrics on hand-made cases with known answers, the eval-openloop command on
real generated data, and one closed-loop run with a trained checkpoint."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from keyframes import key_frame
from pipeline_data import tiny_checkpoint, tiny_dataset

from bridgead.evaluation.detection import FrameBoxes, detection_metrics
from bridgead.evaluation.mapping import chamfer, map_metrics, resample
from bridgead.evaluation.motion import motion_metrics
from bridgead.evaluation.planning import collisions, planning_metrics
from bridgead.evaluation.tracking import tracking_metrics
from bridgead.interface import T_MOT, T_PLAN


def test_planning_l2_averages_the_steps_up_to_each_horizon():
    f = key_frame()
    plan = f.ego_future + np.array([0.0, 1.0])          # 1 m lateral error at every step
    m = planning_metrics([f], [plan])
    assert m["plan_l2_1s"] == pytest.approx(1.0) and m["plan_l2_avg"] == pytest.approx(1.0)
    plan = f.ego_future.copy()
    plan[5] += [3.0, 0.0]                               # only the 3 s waypoint is off, by 3 m
    m = planning_metrics([f], [plan])
    assert m["plan_l2_1s"] == 0.0 and m["plan_l2_2s"] == 0.0
    assert m["plan_l2_3s"] == pytest.approx(0.5)        # mean over 6 waypoints


def test_planning_l2_is_also_split_by_hard_frames_against_the_cruising_baseline():
    cruise = key_frame()                                    # the expert keeps 10 m/s straight on
    stop = np.stack([np.minimum(np.arange(1, T_PLAN + 1) * 5.0, 6.0), np.zeros(T_PLAN)], axis=1)
    brake = key_frame(ego_future=stop)                      # the expert stops 6 m ahead
    m = planning_metrics([cruise, brake], [cruise.ego_future, stop])     # a perfect planner
    assert m["plan_l2_avg"] == 0.0 and m["plan_l2_avg_hard"] == 0.0
    assert m["plan_frames"] == 2 and m["plan_frames_hard"] == 1
    # Cruising is exact on the first frame, wrong on the braking one.
    expect = np.mean([np.mean(np.abs(np.arange(1, 2 * h + 1) * 5.0 - stop[:2 * h, 0])) for h in (1, 2, 3)])
    assert m["cruise_l2_avg_hard"] == pytest.approx(expect)
    assert m["cruise_l2_avg"] == pytest.approx(expect / 2)
    # A planner that ignores the threat scores the cruising baseline.
    blind = planning_metrics([cruise, brake], [cruise.ego_future, cruise.ego_future])
    assert blind["plan_l2_avg_hard"] == pytest.approx(blind["cruise_l2_avg_hard"])
    none_hard = planning_metrics([cruise], [cruise.ego_future])
    assert none_hard["plan_frames_hard"] == 0 and np.isnan(none_hard["plan_l2_avg_hard"])


def test_oracle_mode_l2_is_the_best_commanded_mode_in_hindsight():
    cruise = key_frame()
    stop = np.stack([np.minimum(np.arange(1, T_PLAN + 1) * 5.0, 6.0), np.zeros(T_PLAN)], axis=1)
    brake = key_frame(ego_future=stop)
    # Two modes, cruising and stopping; the planner picks cruising both times.
    modes = np.stack([cruise.ego_future, stop])
    m = planning_metrics([cruise, brake], [cruise.ego_future, cruise.ego_future], [modes, modes])
    assert m["plan_l2_avg_oracle"] == 0.0 and m["plan_l2_avg_hard_oracle"] == 0.0   # the scores lose it all
    assert m["plan_l2_avg_hard"] > 1.0
    # Modes that never stop: the oracle is no better than the plan (the shapes lose it).
    late = np.stack([cruise.ego_future, cruise.ego_future + [0.0, 0.5]])
    m = planning_metrics([brake], [cruise.ego_future], [late])
    assert m["plan_l2_avg_hard_oracle"] == pytest.approx(m["plan_l2_avg_hard"])
    assert "plan_l2_avg_oracle" not in planning_metrics([brake], [stop])


def test_stopped_obstacle_frames_are_a_standing_actor_in_the_ego_lane_ahead_at_speed():
    from bridgead.evaluation.planning import is_stopped_obstacle_frame

    def car(x, y=0.0, vx=0.0):
        return np.array([[x, y, 0.8, 4.5, 1.9, 1.6, 0.0, vx, 0.0]])

    stop = np.stack([np.minimum(np.arange(1, T_PLAN + 1) * 5.0, 8.0), np.zeros(T_PLAN)], axis=1)
    blocked = key_frame(boxes=car(15.0), ego_future=stop)
    assert is_stopped_obstacle_frame(blocked)
    for other in (key_frame(boxes=car(15.0, vx=8.0)),            # moving: a lead car
                  key_frame(boxes=car(15.0, y=3.5)),             # the next lane
                  key_frame(boxes=car(40.0)), key_frame(boxes=car(-10.0)), key_frame()):
        assert not is_stopped_obstacle_frame(other)
    slow = key_frame(boxes=car(15.0))
    slow.speed = 4.0
    assert not is_stopped_obstacle_frame(slow)
    # The subset's metrics: a planner that cruises into the car is off by the braking
    # distance there, the stopping mode would have been exact.
    cruise = key_frame()
    modes = np.stack([cruise.ego_future, stop])
    m = planning_metrics([cruise, blocked], [cruise.ego_future, cruise.ego_future], [modes, modes])
    assert m["plan_frames_stopped"] == 1 and m["plan_frames"] == 2
    assert m["plan_l2_avg_stopped"] == pytest.approx(m["cruise_l2_avg_stopped"])
    assert m["plan_l2_avg_stopped"] > 1.0
    assert m["plan_l2_avg_stopped_oracle"] == 0.0
    assert np.isnan(planning_metrics([cruise], [cruise.ego_future])["plan_l2_avg_stopped"])


def test_collision_rate_uses_boxes_at_the_same_future_time():
    car = np.array([[21.0, 0.0, 0.8, 4.6, 1.9, 1.6, 0.0, 0.0, 0.0]])   # stopped 21 m ahead
    f = key_frame(car)
    # Driving on at 10 m/s, the ego box (rear axle + 1.3 m, 4.5 m long) overlaps it at 2 s
    # (x 19.05..23.55 against 18.7..23.3) and has passed through it at 2.5 s.
    hits = collisions(f, f.ego_future)
    assert hits.tolist() == [False, False, False, True, False, False]
    m = planning_metrics([f], [f.ego_future])
    assert m["plan_collision_1s"] == 0.0
    assert m["plan_collision_2s"] == pytest.approx(0.25) and m["plan_collision_3s"] == pytest.approx(1 / 6)
    # Swerving one lane to the left clears it; so does a car that drives away at 10 m/s.
    assert not collisions(f, f.ego_future + np.array([0.0, 3.5])).any()
    away = f.gt_future.copy()
    away[0, :, 0] += np.arange(1, T_MOT + 1) * 5.0
    assert not collisions(key_frame(car, future=away), f.ego_future).any()


def _boxes(xy, yaw=0.0, ids=None, scores=None):
    xy = np.asarray(xy, float).reshape(-1, 2)
    b = np.zeros((len(xy), 9))
    b[:, :2] = xy
    b[:, 2:6] = [0.8, 4.6, 1.9, 1.6]
    b[:, 6] = yaw
    scores = np.ones(len(xy)) if scores is None else np.asarray(scores)
    ids = np.arange(len(xy)) if ids is None else np.asarray(ids)
    return FrameBoxes(b, np.zeros(len(xy), np.int64), scores, ids)


def test_detection_map_and_nds_follow_the_nuscenes_definitions():
    gts = [_boxes([[10, 0], [20, 3]]), _boxes([[15, -3]])]
    perfect = detection_metrics(gts, gts)
    assert perfect["det_map"] == pytest.approx(1.0) and perfect["det_nds"] == pytest.approx(1.0)
    # 0.7 m off: misses the 0.5 m threshold, matches at 1, 2 and 4 m: AP 0.75; ATE 0.7 m.
    shifted = [FrameBoxes(g.boxes + np.r_[0.7, np.zeros(8)], g.classes, g.scores, g.ids) for g in gts]
    m = detection_metrics(gts, shifted)
    assert m["det_map"] == pytest.approx(0.75)
    assert m["det_mate"] == pytest.approx(0.7, abs=1e-6)
    assert m["det_nds"] == pytest.approx((5 * 0.75 + (1 - 0.7) + 3) / 9)
    # False positives ranked above the true ones lower the precision.
    noisy = [FrameBoxes(np.vstack([g.boxes, g.boxes + np.r_[30.0, np.zeros(8)]]),
                        np.zeros(2 * len(g.classes), np.int64),
                        np.r_[np.full(len(g.classes), 0.5), np.full(len(g.classes), 0.9)],
                        np.arange(2 * len(g.classes))) for g in gts]
    assert detection_metrics(gts, noisy)["det_map"] < 0.6


def test_tracking_amota_and_identity_switches():
    scene_gt = [_boxes([[10 + t, 0], [20 + t, 3.5]], ids=[1, 2]) for t in range(6)]
    perfect = [[(g, g) for g in scene_gt]]
    m = tracking_metrics(perfect)
    assert m["track_amota"] == pytest.approx(1.0) and m["track_ids"] == 0
    assert m["track_amotp"] == pytest.approx(0.0)
    # The tracker swaps the two ids from frame 3 on: two identity switches.
    swapped = [(g, _boxes(g.boxes[:, :2], ids=[1, 2] if t < 3 else [2, 1])) for t, g in enumerate(scene_gt)]
    m = tracking_metrics([swapped])
    assert m["track_ids"] == 2 and m["track_amota"] < 1.0


def test_motion_min_ade_fde_miss_rate_and_epa():
    gt = _boxes([[10, 0]])
    fut = np.stack([10 + np.arange(1, T_MOT + 1), np.zeros(T_MOT)], axis=1)[None]     # (1, T, 2)
    valid = np.ones((1, T_MOT), bool)
    good = fut[:, None]                                          # one mode, exact
    bad = fut[:, None] + np.array([0.0, 3.0])                    # 3 m off all along
    both = np.concatenate([bad, good], axis=1)                   # best mode exact
    m = motion_metrics([gt], [fut[0][None]], [valid], [gt], [both], 0.3)
    assert m["motion_min_ade"] == 0.0 and m["motion_min_fde"] == 0.0 and m["motion_epa"] == 1.0
    m = motion_metrics([gt], [fut[0][None]], [valid], [gt], [bad], 0.3)
    assert m["motion_min_fde"] == pytest.approx(3.0) and m["motion_miss_rate"] == 1.0
    assert m["motion_epa"] == 0.0


def test_map_ap_with_chamfer_thresholds():
    line = np.stack([np.linspace(0, 30, 10), np.full(10, 3.5)], axis=1)
    assert chamfer(resample(line), resample(line)) == 0.0
    rng = (-10.0, -20.0, 50.0, 20.0)
    exact = map_metrics([[line]], [np.array([0])], [[line]], [np.array([0])], [np.array([0.9])], rng)
    assert exact["map_ap_lane_divider"] == pytest.approx(1.0)
    off = line + np.array([0.0, 1.2])                            # 1.2 m away: only the 1.5 m threshold
    m = map_metrics([[line]], [np.array([0])], [[off]], [np.array([0])], [np.array([0.9])], rng)
    assert m["map_ap_lane_divider"] == pytest.approx(1 / 3)
    assert math.isnan(m.get("map_ap_road_boundary", math.nan))


def test_eval_openloop_command_reports_every_metric_on_generated_data(capsys):
    from campaigns.cli.main import main

    data, ckpt = tiny_dataset(), tiny_checkpoint()
    assert main(["eval-openloop", "--data", str(data), "--checkpoint", str(ckpt), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("plan_l2_1s", "plan_l2_2s", "plan_l2_3s", "plan_l2_avg", "plan_collision_1s",
                "plan_collision_3s", "det_map", "det_nds", "track_amota", "track_amotp", "track_ids",
                "motion_min_ade", "motion_epa", "map_map", "plan_l2_avg_oracle", "plan_l2_avg_hard_oracle",
                "plan_frames_stopped", "plan_l2_avg_stopped"):
        assert key in result
    assert result["frames"] >= 10
    assert all(np.isfinite(result[k]) for k in ("plan_l2_avg", "plan_collision_avg", "det_nds"))


def test_eval_openloop_takes_a_swerve_keep_margin_in_place_of_the_checkpoint_s(capsys):
    from campaigns.cli.main import main

    data = tiny_dataset()
    results = {}
    for margin in ("-100", "100"):      # always shift / never shift (the shipped checkpoint has the head)
        assert main(["eval-openloop", "--data", str(data), "--max-scenes", "1", "--threads", "2",
                     "--swerve-keep-margin", margin, "--json"]) == 0
        results[margin] = json.loads(capsys.readouterr().out)
        assert results[margin]["swerve_keep_margin"] == float(margin)
    assert results["-100"]["plan_l2_avg"] > results["100"]["plan_l2_avg"] + 0.1
    assert results["-100"]["det_map"] == results["100"]["det_map"]          # only the plan changes
    # a checkpoint without a swerve head is refused with a clear error
    assert main(["eval-openloop", "--data", str(data), "--checkpoint", str(tiny_checkpoint()),
                 "--swerve-keep-margin", "1", "--json"]) == 2
    assert "has no swerve head" in capsys.readouterr().err
    # so is a heads choice naming an unknown head, or one the checkpoint lacks
    for heads, message in (("speed,wings", "unknown head(s) 'wings'"), ("speed", "has no speed head")):
        assert main(["eval-openloop", "--data", str(data), "--checkpoint", str(tiny_checkpoint()),
                     "--heads", heads, "--json"]) == 2
        assert message in capsys.readouterr().err


def test_eval_openloop_takes_several_directories_as_one_split(tmp_path, capsys):
    import shutil

    from campaigns.cli.main import main

    data, ckpt = tiny_dataset(), tiny_checkpoint()
    halves = [tmp_path / "a", tmp_path / "b"]
    scenes = sorted(data.glob("scene_*.npz"))
    assert len(scenes) >= 2
    for half, group in zip(halves, (scenes[:1], scenes[1:]), strict=True):
        half.mkdir()
        for shard in group:
            for part in (shard, shard.with_suffix(".json")):
                shutil.copy(part, half / part.name)
    args = ["eval-openloop", "--checkpoint", str(ckpt), "--json", "--data"]
    assert main(args + [str(data)]) == 0
    whole = json.loads(capsys.readouterr().out)
    assert main(args + [str(h) for h in halves]) == 0
    split = json.loads(capsys.readouterr().out)
    assert split["data"] == [str(h) for h in halves] and split["frames"] == whole["frames"]
    assert split["plan_l2_avg"] == pytest.approx(whole["plan_l2_avg"])
    assert main(args + [str(halves[0]), str(halves[0])]) == 2
    assert "given twice" in capsys.readouterr().err


def test_a_closed_loop_run_with_the_trained_checkpoint(tmp_path):
    from campaigns.jobs import plan_jobs
    from campaigns.runner import execute_run
    from campaigns.schema import parse_campaign

    ckpt = tiny_checkpoint()
    text = f"""
name: tiny-closed-loop
seed: 1
runs_per_scenario: 1
duration_s: 2
planner: {{name: bridgead, checkpoint: "{ckpt}"}}
controller: {{name: mpc}}
scenarios:
  - id: empty-road
    type: control
    world: straight
    ego: {{speed_mps: 10}}
"""
    campaign = parse_campaign(text)
    row = execute_run(campaign, plan_jobs(campaign)[0])
    assert row["status"] == "ok", row.get("error")
    assert row["planner"] == "bridgead" or campaign.planner.name == "bridgead"
    assert row["progress"] is not None and np.isfinite(row["progress"])


def _plans_on(world_name: str, actors, speed: float, frames: int = 4):
    """Plans of the shipped checkpoint over the first `frames` key frames of a world
    (the ego held on its lane at `speed` by the MPC along a straight reference)."""
    from bridgead.adapter import DEFAULT_CHECKPOINT, BridgeADPlanner
    from campaigns.observation import build_observation
    from worlds import build_world

    assert DEFAULT_CHECKPOINT.is_file(), "the shipped checkpoint is missing"
    planner = BridgeADPlanner(num_threads=1)
    planner.reset()
    world = build_world(world_name, actors=actors, ego_speed=speed)
    try:
        world.reset()
        plans = []
        for _ in range(frames):
            plans.append(planner.plan(build_observation(world, world.route, False, True)).trajectory)
            for _ in range(int(0.5 / world.dt)):             # coast 0.5 s at the initial speed
                world.step(_hold(world, speed))
        return plans
    finally:
        world.close()


def _hold(world, speed):
    from controllers.interface import Actuation

    return Actuation(steering=0.0, acceleration=0.5 * (speed - world.ego_state().vx))


def test_shipped_checkpoint_drives_on_at_about_the_ego_speed_on_an_empty_road():
    plans = _plans_on("straight", [], 10.0)
    last = plans[-1]
    assert np.all(np.diff(last[:, 0]) > 0)                     # moves forward, monotonically
    assert 0.6 * 30.0 <= last[-1, 0] <= 1.4 * 30.0             # about 10 m/s over 3 s
    assert abs(last[-1, 1]) < 1.5                              # stays in its lane


def test_shipped_checkpoint_slows_or_swerves_for_a_stopped_car_ahead():
    from worlds import ActorSpec

    free = _plans_on("straight", [], 10.0)[-1]
    car = ActorSpec(kind="car", waypoints=[(0.0, 30.0, 0.0)], target=True, actor_id=1)
    blocked = _plans_on("straight", [car], 10.0)[-1]
    slower = blocked[-1, 0] < free[-1, 0] - 3.0
    swerves = abs(blocked[-1, 1]) > 1.5
    assert slower or swerves, f"free-road plan {free[-1]}, stopped-car plan {blocked[-1]}"
