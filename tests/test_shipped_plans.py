"""The shipped checkpoint's plans, bit for bit, on recorded observations.

`tests/data/shipped_plans.npz` holds 16 observations (two closed-loop runs of
`campaigns/ncap.yaml` scenarios, `frontal-car-straight` and `vru-pedestrian-left`,
8 frames each, rendered at the model's 256x96 input) and the outputs the shipped
checkpoint gave on them at commit fc4ad92, before the heads moved out of the model.
Refactors must leave every value unchanged; a change of the model or the checkpoint
that is meant to change plans regenerates the file and says so.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bridgead.interface import CAMERA_NAMES, Command, EgoState, Observation

DATA = Path(__file__).parent / "data" / "shipped_plans.npz"


def recorded_runs() -> tuple[dict[str, np.ndarray], list[list[Observation]]]:
    data = dict(np.load(DATA))
    runs = []
    for s in range(int(data["n_scenes"])):
        frames = []
        for f in range(int(data["n_frames"])):
            p = f"s{s}_f{f}_"
            frames.append(Observation(
                timestamp=float(data[p + "timestamp"]),
                images={cam: data[p + "img_" + cam] for cam in CAMERA_NAMES},
                calibration={cam: (data[p + "K_" + cam], data[p + "c2e_" + cam]) for cam in CAMERA_NAMES},
                ego2world=data[p + "ego2world"],
                ego_state=EgoState(speed=float(data[p + "ego_speed"]), velocity=data[p + "ego_velocity"],
                                   acceleration=data[p + "ego_accel"],
                                   yaw_rate=float(data[p + "ego_yaw_rate"]), canbus=data[p + "ego_canbus"]),
                route=data[p + "route"],
                command=Command(str(data[p + "command"])),
            ))
        runs.append(frames)
    return data, runs


@pytest.fixture(scope="module")
def recorded() -> tuple[dict[str, np.ndarray], list[list[Observation]]]:
    return recorded_runs()


def driven_frames(planner, runs: list[list[Observation]]):
    """(label, key prefix of the recorded outputs, plan) of every recorded frame, the planner
    reset at each run's start."""
    for s, frames in enumerate(runs):
        planner.reset()
        for f, obs in enumerate(frames):
            plan, p = planner.plan(obs), f"s{s}_f{f}_out_"
            yield f"scene {s} frame {f}", p, plan


def assert_recorded_modes(plan, data: dict[str, np.ndarray], p: str) -> None:
    np.testing.assert_array_equal(plan.aux.plan_modes, data[p + "plan_modes"].astype(np.float64))
    assert plan.aux.chosen_mode == int(data[p + "plan_mode_index"])


def test_shipped_checkpoint_plans_are_unchanged(recorded) -> None:
    from bridgead.adapter import BridgeADPlanner

    data, runs = recorded
    swerved = 0
    for label, p, plan in driven_frames(BridgeADPlanner(), runs):
        np.testing.assert_array_equal(plan.trajectory, data[p + "plan"].astype(np.float64), err_msg=label)
        assert_recorded_modes(plan, data, p)
        keep = data[p + "box_scores"] >= 0.3
        np.testing.assert_array_equal(plan.aux.boxes, data[p + "boxes"][keep, :7].astype(np.float64))
        swerved += float(data[p + "plan_lateral_offset"]) != 0.0
    assert swerved >= 1, "the recording should exercise the swerve head"


def test_without_heads_the_plan_is_the_recorded_chosen_mode(recorded) -> None:
    """heads="none" is the paper's model: its plan is the chosen mode before the heads."""
    from bridgead.adapter import BridgeADPlanner

    data, runs = recorded
    for label, p, plan in driven_frames(BridgeADPlanner(heads="none"), runs):
        np.testing.assert_array_equal(plan.trajectory, data[p + "plan_path"].astype(np.float64),
                                      err_msg=f"{label}: plan without heads")
        assert_recorded_modes(plan, data, p)


def test_speed_and_gate_heads_alone_time_the_chosen_mode(recorded) -> None:
    """heads=["speed", "gate"]: no swerve, so the plan lies on the chosen mode's path (extended)."""
    from bridgead.adapter import BridgeADPlanner

    data, runs = recorded
    planner = BridgeADPlanner(heads=["speed", "gate"])
    assert planner.model.heads.swerve is None and planner.model.heads.gate is not None
    for _, p, plan in driven_frames(planner, runs[:1]):
        assert np.isfinite(plan.trajectory).all()
        mode = data[p + "plan_path"]
        # every waypoint on the mode's polyline from the ego or its straight extension: its lateral
        # distance to the nearest segment is ~0
        line = np.vstack([[0.0, 0.0], mode, mode[-1] + 60.0 * (mode[-1] - mode[-2]) /
                          max(np.linalg.norm(mode[-1] - mode[-2]), 1e-6)])
        for point in plan.trajectory:
            a, b = line[:-1], line[1:]
            t = np.clip(((point - a) * (b - a)).sum(-1) / np.maximum(((b - a) ** 2).sum(-1), 1e-12), 0, 1)
            assert np.min(np.linalg.norm(a + t[:, None] * (b - a) - point, axis=-1)) < 1e-3
