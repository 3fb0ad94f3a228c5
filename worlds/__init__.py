"""MuJoCo worlds: roads and map, the physical ego car, scripted actors, cameras, collisions.

Public API (docs/internal_apis.md, "worlds"): build_world, WORLD_NAMES, ActorSpec,
ACTOR_KINDS, WorldError, PhysicsDivergence.
"""

import os

# Headless rendering: MuJoCo picks its GL backend when it is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

from worlds.actors import ACTOR_KINDS, ACTOR_SIZES, ActorSpec
from worlds.errors import PhysicsDivergence, WorldError
from worlds.world import WORLD_NAMES, ActorState, World, build_world

__all__ = ["ACTOR_KINDS", "ACTOR_SIZES", "ActorSpec", "ActorState", "PhysicsDivergence", "World",
           "WORLD_NAMES", "WorldError", "build_world"]
