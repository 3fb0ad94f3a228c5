"""The model on a real rendered frame: worlds' calibration and the model's projection agree,
and the adapter plans on a real Observation (no simulator stand-ins)."""

import numpy as np
import torch

from bridgead.adapter import BridgeADPlanner
from bridgead.interface import CAMERA_NAMES
from bridgead.model.config import get_config
from bridgead.model.geometry import project_points


def render(actors):
    from campaigns.observation import build_observation
    from worlds import build_world

    world = build_world("straight", route="straight", actors=actors, ego_speed=10.0, render_size=(352, 128))
    try:
        world.reset()
        return build_observation(world, world.route, privileged=True, with_images=True)
    finally:
        world.close()


def test_projected_box_centre_lands_on_the_rendered_car():
    from worlds import ActorSpec

    car = ActorSpec(kind="car", waypoints=[(0.0, 20.0, 0.0), (10.0, 20.0, 0.0)], target=True, actor_id=1)
    empty, scene = render([]), render([car])
    centre = torch.tensor(scene.ground_truth.boxes[:, :3], dtype=torch.float32)[None]      # (1, 1, 3)
    ks = torch.tensor(np.stack([scene.calibration[c][0] for c in CAMERA_NAMES]), dtype=torch.float32)[None]
    c2e = torch.tensor(np.stack([scene.calibration[c][1] for c in CAMERA_NAMES]), dtype=torch.float32)[None]
    uv, in_front = project_points(centre, ks, c2e)
    assert bool(in_front[0, 0, 0]) and not bool(in_front[0, 3, 0])     # seen ahead, behind CAM_BACK
    diff = np.abs(scene.images["CAM_FRONT"].astype(int) - empty.images["CAM_FRONT"].astype(int)).sum(-1) > 30
    rows, cols = np.nonzero(diff)
    assert len(rows) > 50                                             # the car is visible
    u, v = uv[0, 0, 0].tolist()
    assert cols.min() <= u <= cols.max() and rows.min() <= v <= rows.max()
    assert abs(np.median(cols) - u) < 6 and abs(np.median(rows) - v) < 6

    planner = BridgeADPlanner(config=get_config("cpu"), allow_random_init=True)
    plan = planner.plan(scene)
    plan.validate()
    assert plan.aux.plan_modes.shape == (18, 6, 2)
