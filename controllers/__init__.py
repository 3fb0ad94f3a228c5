"""Trajectory tracking: vehicle models, the LTV-MPC on OSQP, reference controllers, tuning.

`build_tracker(name, config_path=None)` builds one of TRACKER_NAMES with its shipped,
tuned config (`controllers/configs/<name>.yaml`) or the given YAML file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

TRACKER_NAMES: tuple[str, ...] = ("mpc", "nmpc", "pure_pursuit", "stanley")


def build_tracker(name: str, config_path: str | Path | None = None, config: Any = None) -> Any:
    """A tracker (controllers.interface.Tracker) by name. `config` (an already validated
    config object) overrides `config_path`; ConfigError names a bad field."""
    from controllers.config import ConfigError, load_config

    if name not in TRACKER_NAMES:
        raise ConfigError(f"unknown tracker {name!r}; known: {', '.join(TRACKER_NAMES)}")
    if config is None:
        config = load_config(name, config_path)
    if name == "pure_pursuit":
        from controllers.pure_pursuit import PurePursuit
        return PurePursuit(config)
    if name == "stanley":
        from controllers.stanley import Stanley
        return Stanley(config)
    if name == "mpc":
        from controllers.mpc import LTVMPC
        return LTVMPC(config)
    from controllers.nmpc import NMPC
    return NMPC(config)


__all__ = ["TRACKER_NAMES", "build_tracker"]
