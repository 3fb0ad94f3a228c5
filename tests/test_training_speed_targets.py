"""The speed head's capped targets on hand-made frames: a blocked chosen path holds the
ego back short of the agent, and nothing else does."""

import numpy as np
import pytest
from keyframes import key_frame

from bridgead.interface import T_MOT, T_PLAN
from bridgead.training.speed_targets import GAP_M, capped_progress, clear_distance

STEPS = np.arange(1, T_PLAN + 1)
STRAIGHT = np.stack([STEPS * 5.0, np.zeros(T_PLAN)], axis=1)          # the chosen path, 10 m/s ahead
FRONT_M = 1.3 + 4.5 / 2                                                # the ego's front from its rear axle


def car(x: float, y: float = 0.0) -> np.ndarray:
    return np.array([[x, y, 0.0, 4.5, 1.9, 1.6, 0.0, 0.0, 0.0]])


def moving(x0: float, y0: float, vx: float, vy: float) -> tuple[np.ndarray, np.ndarray]:
    """A car at (x0, y0) moving at (vx, vy): its box and its future centres (1, T_MOT, 2)."""
    t = np.arange(1, T_MOT + 1) * 0.5
    box = car(x0, y0)
    box[0, 6] = np.arctan2(vy, vx)
    box[0, 7:9] = vx, vy
    return box, np.stack([x0 + vx * t, y0 + vy * t], axis=1)[None]


def targets(frame, path=STRAIGHT) -> np.ndarray:
    clear = clear_distance([frame], path[None], frame.ego_future[None])
    return capped_progress(frame.ego_future[None], clear)[0]


def test_a_stopped_car_on_the_chosen_path_holds_the_ego_short_of_it():
    frame = key_frame(boxes=car(20.0))
    stop = 20.0 - 4.5 / 2 - FRONT_M - GAP_M                              # 12.95 m
    np.testing.assert_allclose(targets(frame), np.minimum(STEPS * 5.0, stop))
    # The same car off the chosen path: the path swerving round it is not held back.
    swerve = STRAIGHT.copy()
    swerve[:, 1] = np.minimum(STEPS * 1.5, 3.5)
    assert targets(frame, swerve) == pytest.approx(np.linalg.norm(np.diff(
        np.vstack([[0, 0], frame.ego_future]), axis=0), axis=1).cumsum())


def test_cars_beside_behind_or_already_passed_do_not_block():
    for box, future in (moving(10.0, 3.5, 10.0, 0.0),                 # the next lane
                        moving(-8.0, 0.0, 10.0, 0.0),                 # following the ego
                        moving(24.0, 0.0, 12.0, 0.0)):                # a faster lead car
        frame = key_frame(boxes=box, future=future)
        assert targets(frame) == pytest.approx(STEPS * 5.0)
    # A car crossing the path 14 m ahead at 2.5 s, after the ego (at 10 m/s) has gone by.
    box, future = moving(14.0, 12.5, 0.0, -5.0)
    assert targets(key_frame(boxes=box, future=future)) == pytest.approx(STEPS * 5.0)


def test_an_oncoming_car_stops_the_ego_and_the_target_never_decreases():
    box, future = moving(40.0, 0.0, -8.0, 0.0)
    target = targets(key_frame(boxes=box, future=future))
    assert np.all(np.diff(target) >= 0) and target[0] >= 0
    # At 3 s the car's rear... its front is at 40 - 24 - 2.25 = 13.75 m: held that far back from the start.
    assert target[-1] == pytest.approx(40.0 - 8.0 * 3.0 - 4.5 / 2 - FRONT_M - GAP_M)
    assert target[-1] < 5.0 * T_PLAN / 2


def test_without_blocks_the_capped_target_is_the_experts_distance():
    frame = key_frame()
    bent = np.stack([STEPS * 4.0, STEPS ** 2 * 0.2], axis=1)
    frame.ego_future = bent
    expert = np.linalg.norm(np.diff(np.vstack([[0, 0], bent]), axis=0), axis=1).cumsum()
    assert targets(frame) == pytest.approx(expert)
    assert capped_progress(bent[None], np.full((1, T_PLAN), np.inf))[0] == pytest.approx(expert)
    # A negative clear distance (a block reaching the ego's front) is a target of 0.
    assert capped_progress(bent[None], np.full((1, T_PLAN), -3.0))[0] == pytest.approx(np.zeros(T_PLAN))
