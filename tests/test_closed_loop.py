"""The one closed loop (campaigns.loop) that campaign runs and data generation share:
plan -> reference, the rates and their check, and the checks data generation now gets too."""

from __future__ import annotations

import numpy as np
import pytest

from bridgead.interface import PLAN_DT, T_PLAN, Plan
from campaigns.loop import RunTimeout, loop_rates, plan_to_reference, run_loop


def test_a_plan_becomes_a_reference_from_the_current_pose_at_the_plan_times():
    yaw = 0.3
    e2w = np.eye(4)
    e2w[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    e2w[:2, 3] = [5.0, -2.0]
    traj = np.stack([np.arange(1, T_PLAN + 1) * 2.0, np.zeros(T_PLAN)], axis=1)
    ref = plan_to_reference(Plan(trajectory=traj), e2w, 7.0)
    np.testing.assert_allclose(ref.t, 7.0 + PLAN_DT * np.arange(T_PLAN + 1))
    np.testing.assert_allclose(ref.xy[0], [5.0, -2.0])
    np.testing.assert_allclose(ref.xy[1], [5.0 + 2.0 * np.cos(yaw), -2.0 + 2.0 * np.sin(yaw)])


def test_rates_are_checked_the_planner_period_must_be_a_multiple_of_the_trackers():
    rates = loop_rates(0.002, 0.05)
    assert (rates.ctrl_every, rates.plan_every) == (25, 250)
    with pytest.raises(ValueError, match="not a multiple of the tracker period"):
        loop_rates(0.002, 0.3)


def _scene():
    from campaigns.datagen.scenes import ActorPlan, SceneSpec

    car = ActorPlan(kind="car", waypoints=[(0.0, 40.0, 0.0)], target=True, role="stationary")
    return SceneSpec(index=0, seed=0, world="straight", route="straight", ego_speed=10.0, duration=1.0,
                     family="stationary", actors=[car])


def test_data_generation_runs_the_shared_loop_with_its_timeout_check():
    from campaigns.datagen.record import RecordOptions, record_scene

    with pytest.raises(RunTimeout, match="wall-clock budget"):
        record_scene(_scene(), RecordOptions(timeout_s=0.0))


class _NotAPlan:
    name = "broken"

    def reset(self) -> None:
        pass

    def plan(self, observation):
        return observation.ego_state


def test_the_loop_refuses_an_answer_that_is_not_a_plan_for_campaigns_and_data_generation():
    from campaigns.observation import build_observation
    from controllers import build_tracker
    from worlds import build_world

    world = build_world("straight", route="straight", actors=[], ego_speed=5.0, render_size=(64, 32))
    try:
        with pytest.raises(TypeError, match="returned EgoState, not a Plan"):
            run_loop(world, build_tracker("mpc"), _NotAPlan(), 100,
                     lambda step, t: build_observation(world, world.route, True, False))
    finally:
        world.close()


def test_the_loop_ends_at_a_collision_and_when_observe_says_so():
    from campaigns.observation import build_observation
    from campaigns.planners import build_planner
    from controllers import build_tracker
    from worlds import build_world

    world = build_world("straight", route="straight", actors=[], ego_speed=5.0, render_size=(64, 32))
    try:
        seen = []

        def observe(step, t):
            seen.append(step)
            return None if len(seen) == 3 else build_observation(world, world.route, True, False)

        end = run_loop(world, build_tracker("mpc"), build_planner("expert"), 10_000, observe)
        assert seen == [0, 250, 500]              # plans at 2 Hz of 500 Hz physics; the third ends it
        assert end.collision is None and len(end.planner_ms) == 2
        assert world.time == pytest.approx(1.0)
    finally:
        world.close()


def test_an_extension_keeps_the_loop_going_while_unresolved_capped():
    from campaigns.loop import Extension
    from campaigns.observation import build_observation
    from campaigns.planners import build_planner
    from controllers import build_tracker
    from worlds import build_world

    world = build_world("straight", route="straight", actors=[], ego_speed=5.0, render_size=(64, 32))
    try:
        def run(unresolved_until: float, max_steps: int) -> tuple[float, list[float]]:
            asked: list[float] = []

            def unresolved() -> bool:
                asked.append(world.time)
                return world.time < unresolved_until - 1e-9

            run_loop(world, build_tracker("mpc"), build_planner("no_action"), 250,
                     lambda step, t: build_observation(world, world.route, True, False),
                     extension=Extension(max_steps, unresolved))
            return world.time, asked

        t, asked = run(0.0, 1000)                 # resolved at n_steps: ends exactly there
        assert t == pytest.approx(0.5) and asked == pytest.approx([0.5])
        t, asked = run(0.8, 1000)                 # asked at n_steps, then at every control step
        assert t == pytest.approx(0.8) and asked == pytest.approx([0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8])
        t, _ = run(99.0, 100)                     # never resolved: the cap (100 steps of 2 ms)
        assert t == pytest.approx(0.7)
    finally:
        world.close()
