"""The physical MuJoCo car as a `controllers.interface.Plant` (no rendering, no actors)."""

from __future__ import annotations

from controllers.interface import Actuation, VehicleState
from worlds.errors import WorldError
from worlds.vehicle import VehicleParams
from worlds.world import build_world


class MujocoCarPlant:
    """reset(state) puts the car at `state` (its t becomes the simulation time);
    step(actuation, dt) holds the actuation for dt s, a whole multiple of the 2 ms physics
    step, and returns the new state."""

    def __init__(self, world_name: str = "straight", vehicle: VehicleParams | None = None):
        self.world = build_world(world_name, render_size=None, vehicle=vehicle)
        self.dt = self.world.dt

    def reset(self, state: VehicleState) -> VehicleState:
        return self.world.place_ego(state)

    def step(self, actuation: Actuation, dt: float) -> VehicleState:
        n = round(dt / self.world.dt)
        if n < 1 or abs(n * self.world.dt - dt) > 1e-9:
            raise WorldError(f"plant step dt = {dt} s is not a positive multiple of the physics step "
                             f"{self.world.dt} s")
        state = None
        for _ in range(n):
            state = self.world.step(actuation)
        return state

    @property
    def state(self) -> VehicleState:
        return self.world.ego_state()

    @property
    def params(self) -> VehicleParams:
        return self.world.params
