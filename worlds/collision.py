"""Ego-actor collisions, read from MuJoCo's contact list (not a separate box test)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class Collision:
    """The first ego-actor contact. time s; impact_speed = |v_ego - v_actor| m/s at that
    moment; velocities (2,) world m/s; position (2,) world xy of the contact point, m."""

    time: float
    actor_id: int
    actor_kind: str
    impact_speed: float
    ego_velocity: np.ndarray
    actor_velocity: np.ndarray
    position: np.ndarray


class ContactMonitor:
    """Looks up which contacts join an ego geom and an actor geom."""

    def __init__(self, model: mujoco.MjModel, actors: list, ego_body: str = "ego"):
        ego_id = model.body(ego_body).id
        self.is_ego = model.body_rootid[model.geom_bodyid] == ego_id  # (ngeom,) bool
        self.actor_of = np.full(model.ngeom, -1, dtype=int)             # (ngeom,) actor index or -1
        for i in range(len(actors)):
            bid = model.body(f"actor{i}").id
            self.actor_of[model.geom_bodyid == bid] = i

    def first_ego_actor_contact(self, data: mujoco.MjData) -> tuple[int, np.ndarray] | None:
        """(actor index, contact xy) of an ego-actor contact in the current contact list, or None."""
        n = data.ncon
        if n == 0:
            return None
        geoms = data.contact.geom[:n]  # (n, 2)
        a1, a2 = self.actor_of[geoms[:, 0]], self.actor_of[geoms[:, 1]]
        e1, e2 = self.is_ego[geoms[:, 0]], self.is_ego[geoms[:, 1]]
        hit = (e1 & (a2 >= 0)) | (e2 & (a1 >= 0))
        if not hit.any():
            return None
        k = int(np.flatnonzero(hit)[0])
        actor = int(a2[k] if a2[k] >= 0 else a1[k])
        return actor, np.array(data.contact.pos[k][:2])
