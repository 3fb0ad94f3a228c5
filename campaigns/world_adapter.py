"""The few things campaigns need from `worlds` without building a MuJoCo world:
world names, actor kinds and whether a route-relative point lies inside a world.

Static layouts are cheap to build but not free, so they are cached per process.
"""

from __future__ import annotations

import functools
import math

import numpy as np


@functools.cache
def world_names() -> tuple[str, ...]:
    import worlds
    names = getattr(worlds, "WORLD_NAMES", None)
    if names is None:
        from worlds.layouts import LAYOUTS
        names = tuple(LAYOUTS)
    return tuple(names)


@functools.cache
def actor_kinds() -> tuple[str, ...]:
    import worlds
    kinds = getattr(worlds, "ACTOR_KINDS", None)
    if kinds is None:  # the worlds package has not published its list yet
        from bridgead.interface import ACTOR_CLASSES
        kinds = ACTOR_CLASSES
    return tuple(kinds)


@functools.cache
def layout(world: str):
    """The static layout (reference line, routes, map, ground bounds) of a world."""
    from worlds.layouts import LAYOUTS
    return LAYOUTS[world]()


def outside_reason(world: str, s: float, l: float) -> str | None:
    """None when the point (s, l) on the world's reference line lies on its ground area,
    else why not. Points beyond the reference line's ends continue along its tangent
    (as worlds interprets them), so only the ground area bounds them."""
    lay = layout(world)
    xy = np.asarray(lay.reference_line.position(s, l), dtype=float)
    if not np.all(np.isfinite(xy)):
        return "not a finite position"
    x0, y0, x1, y1 = lay.bounds
    if not (x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1):
        return (f"world point ({xy[0]:.1f}, {xy[1]:.1f}) m lies outside the ground area "
                f"x {x0:.0f}..{x1:.0f}, y {y0:.0f}..{y1:.0f} m")
    return None


def route_length(world: str, route: str) -> float:
    lay = layout(world)
    path = lay.routes.get(route)
    if path is None:
        raise KeyError(f"world {world!r} has no route {route!r}; routes: {', '.join(lay.routes)}")
    return float(path.s_end)


def heading_deg(world: str, s: float) -> float:
    return math.degrees(layout(world).reference_line.heading_at(s))
