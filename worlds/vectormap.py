"""A world's vector map: classed polylines for the model and metrics, and the drivable area."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from matplotlib.path import Path as MplPath

from bridgead.interface import MAP_CLASSES


@dataclass
class VectorMap:
    """polylines: list of (P, 2) world xy, m; classes: their names from MAP_CLASSES
    (ped crossings are closed outlines); drivable: list of (Q, 2) polygons whose union is
    the drivable area (the carriageways, pavements excluded)."""

    polylines: list[np.ndarray] = field(default_factory=list)
    classes: list[str] = field(default_factory=list)
    drivable: list[np.ndarray] = field(default_factory=list)

    def __post_init__(self) -> None:
        for c in self.classes:
            if c not in MAP_CLASSES:
                raise ValueError(f"map class {c!r} is not one of {MAP_CLASSES}")
        self._paths = [MplPath(np.asarray(p, dtype=float)) for p in self.drivable]

    def add(self, polyline: np.ndarray, cls: str) -> None:
        if cls not in MAP_CLASSES:
            raise ValueError(f"map class {cls!r} is not one of {MAP_CLASSES}")
        self.polylines.append(np.asarray(polyline, dtype=float))
        self.classes.append(cls)

    def add_drivable(self, polygon: np.ndarray) -> None:
        self.drivable.append(np.asarray(polygon, dtype=float))
        self._paths.append(MplPath(self.drivable[-1]))

    def is_drivable(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which world points (N, 2), m, lie in the drivable area."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        inside = np.zeros(len(pts), dtype=bool)
        for path in self._paths:
            inside |= path.contains_points(pts)
        return inside

    def in_frame(self, world2frame: np.ndarray) -> tuple[list[np.ndarray], list[str]]:
        """Polylines (each (P, 2)) transformed by a (4, 4) world->frame transform (planar part)."""
        R = world2frame[:2, :2]
        t = world2frame[:2, 3]
        return [p @ R.T + t for p in self.polylines], list(self.classes)
