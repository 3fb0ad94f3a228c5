"""Visible road surfaces as quads grouped by material, later merged into one mesh per material.

One mesh per material keeps the number of draw calls (and so the render time) small no
matter how many dashes and zebra stripes a world paints.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from worlds.geometry import Path

# Heights above the ground plane, m: surfaces stack without z-fighting.
Z_ASPHALT = 0.004
Z_PAINT = 0.010
KERB_HEIGHT = 0.12  # pavement top, m (visual only: kerbs have no collision geometry)


class Surfaces:
    """Quads (4, 3) world xyz, m, counter-clockwise seen from above, per material name."""

    def __init__(self) -> None:
        self.quads: dict[str, list[np.ndarray]] = defaultdict(list)

    def quad(self, material: str, corners: np.ndarray) -> None:
        self.quads[material].append(np.asarray(corners, dtype=float))

    def strip(self, material: str, path: Path, s0: float, s1: float, l0: float, l1: float, z: float,
              ds: float = 4.0) -> None:
        """A band along `path` between offsets l0 < l1 (m) from s0 to s1 (m), at height z (m)."""
        n = max(1, int(np.ceil(abs(s1 - s0) / ds)))
        ss = np.linspace(s0, s1, n + 1)
        for a, b in zip(ss[:-1], ss[1:], strict=True):
            p = [path.position(a, l0), path.position(b, l0), path.position(b, l1), path.position(a, l1)]
            self.quad(material, np.array([[q[0], q[1], z] for q in p]))

    def wall(self, material: str, path: Path, s0: float, s1: float, l: float, z0: float, z1: float,
             facing_left: bool, ds: float = 4.0) -> None:
        """A vertical face along `path` at offset l (m) from height z0 to z1 (m)."""
        n = max(1, int(np.ceil(abs(s1 - s0) / ds)))
        ss = np.linspace(s0, s1, n + 1)
        for a, b in zip(ss[:-1], ss[1:], strict=True):
            pa, pb = path.position(a, l), path.position(b, l)
            if facing_left:
                pa, pb = pb, pa
            self.quad(material, np.array([[pa[0], pa[1], z0], [pb[0], pb[1], z0],
                                          [pb[0], pb[1], z1], [pa[0], pa[1], z1]]))

    def dashes(self, material: str, path: Path, s0: float, s1: float, l: float, width: float,
               dash: float = 3.0, gap: float = 6.0) -> None:
        """A dashed line (dash / gap lengths in m) of `width` m centred at offset l."""
        s = s0
        while s < s1:
            self.strip(material, path, s, min(s + dash, s1), l - width / 2, l + width / 2, Z_PAINT, ds=dash)
            s += dash + gap

    def mesh_arrays(self, material: str, uv_scale: float = 0.25) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """vertices (V, 3), faces (F, 3) int, texcoords (V, 2) (world xy times uv_scale)."""
        quads = np.stack(self.quads[material])  # (Q, 4, 3)
        verts = quads.reshape(-1, 3)
        base = np.arange(len(quads))[:, None] * 4
        faces = np.concatenate([base + np.array([0, 1, 2]), base + np.array([0, 2, 3])], axis=0)
        uv = verts[:, :2] * uv_scale  # planar mapping (kerb faces are untextured)
        return verts, faces.astype(int), uv
