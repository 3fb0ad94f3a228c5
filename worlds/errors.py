"""Errors raised by `worlds`: bad input is a WorldError, broken physics a PhysicsDivergence."""

from __future__ import annotations


class WorldError(ValueError):
    """A world cannot be built or used as asked (unknown name, waypoint outside, bad actor spec)."""


class PhysicsDivergence(RuntimeError):
    """The MuJoCo simulation became unstable (NaN state or MuJoCo instability warnings)."""
