"""The named worlds' road layouts: reference line, routes, vector map, ground area, surfaces.

Conventions (DESIGN.md): right-hand traffic, 3.5 m lanes, two lanes each way. The
reference line is the centre of the ego's default lane, the lane next to the centre
line, so the centre line lies at l = +1.75, the oncoming lanes at l = +3.5 and +7.0 and
the ego's outer lane at l = -3.5. The reference line starts at world (0, 0) heading east
(+x) at s = 0, where the ego starts; roads reach back to s = -60 so that the back cameras
see road. Geometry of each world: docs/worlds.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from worlds.geometry import Path
from worlds.surfaces import KERB_HEIGHT, Z_ASPHALT, Z_PAINT, Surfaces
from worlds.vectormap import VectorMap

LANE_WIDTH = 3.5          # m
LANES_PER_SIDE = 2
HALF_ROAD = LANE_WIDTH * LANES_PER_SIDE  # centre line to kerb, m (7.0)
PAVEMENT_WIDTH = 3.0      # m, beyond each kerb
LINE_WIDTH = 0.15         # m, painted lines
CENTRE_OFFSET = LANE_WIDTH / 2  # the centre line's l on the reference line (+1.75 m)
PAVED_HALF = HALF_ROAD + PAVEMENT_WIDTH  # centre line to the pavement's outer edge, m
ROAD_BACK = -60.0         # s where roads begin behind the ego start, m
MARGIN = 40.0             # ground beyond the roads' extent, m


@dataclass
class WorldLayout:
    """Everything static about a world. bounds: (xmin, ymin, xmax, ymax) of the ground area, m."""

    name: str
    description: str
    reference_line: Path
    routes: dict[str, Path]
    default_route: str
    map: VectorMap
    bounds: tuple[float, float, float, float]
    surfaces: Surfaces
    paved: list[np.ndarray] = field(default_factory=list)  # polygons (Q, 2) of road + pavements

    def inside(self, xy: np.ndarray) -> bool:
        """Whether a world point (m) lies on the ground area."""
        x0, y0, x1, y1 = self.bounds
        return bool(x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1)


def _road(surf: Surfaces, vmap: VectorMap, centre: Path, s0: float, s1: float,
          gaps: list[tuple[float, float]] = (), pave_gaps: bool = False) -> None:
    """A two-way road along `centre` (its centre line) from s0 to s1 (m): asphalt, painted
    centre line (solid) and lane dividers (dashed), kerbs with pavements, map polylines.
    `gaps` are s ranges (a junction box) where lines, kerbs and pavements stop, and with
    `pave_gaps` the asphalt too (a crossing road over a road already paved)."""
    pieces: list[tuple[float, float]] = []
    start = s0
    for g0, g1 in sorted(gaps):
        pieces.append((start, g0))
        start = g1
    pieces.append((start, s1))
    for a, b in pieces if pave_gaps else [(s0, s1)]:
        surf.strip("asphalt", centre, a, b, -HALF_ROAD, HALF_ROAD, Z_ASPHALT)
    for a, b in pieces:
        surf.strip("paint", centre, a, b, -LINE_WIDTH / 2, LINE_WIDTH / 2, Z_PAINT)
        vmap.add(centre.polyline(2.0, 0.0, a, b), "lane_divider")
        for l in (-LANE_WIDTH, LANE_WIDTH):
            surf.dashes("paint", centre, a, b, l, LINE_WIDTH)
            vmap.add(centre.polyline(2.0, l, a, b), "lane_divider")
        # Edge lines just inside the kerbs.
        for l in (-HALF_ROAD + 0.3, HALF_ROAD - 0.3):
            surf.strip("paint", centre, a, b, l - LINE_WIDTH / 2, l + LINE_WIDTH / 2, Z_PAINT)
        for side in (-1, 1):
            l_kerb = side * HALF_ROAD
            l_out = side * (HALF_ROAD + PAVEMENT_WIDTH)
            surf.strip("pavement", centre, a, b, min(l_kerb, l_out), max(l_kerb, l_out), KERB_HEIGHT)
            surf.wall("kerb", centre, a, b, l_kerb, 0.0, KERB_HEIGHT, facing_left=side < 0)
            surf.strip("kerb", centre, a, b, min(l_kerb, l_kerb + side * 0.25),
                       max(l_kerb, l_kerb + side * 0.25), KERB_HEIGHT + 0.002)


def _zebra(surf: Surfaces, vmap: VectorMap, centre: Path, s: float, depth: float = 4.0) -> None:
    """A zebra crossing across the road at centre-line s (m), `depth` m along the road."""
    l = -HALF_ROAD + 0.5
    while l + 0.5 <= HALF_ROAD - 0.5 + 1e-9:
        surf.strip("paint", centre, s - depth / 2, s + depth / 2, l, l + 0.5, Z_PAINT, ds=depth)
        l += 1.0
    a, b = s - depth / 2, s + depth / 2
    outline = np.array([centre.position(a, -HALF_ROAD), centre.position(b, -HALF_ROAD),
                        centre.position(b, HALF_ROAD), centre.position(a, HALF_ROAD),
                        centre.position(a, -HALF_ROAD)])
    vmap.add(outline, "ped_crossing")


def _carriageway(centre: Path, s0: float, s1: float, half_width: float = HALF_ROAD) -> np.ndarray:
    """The polygon (Q, 2) of a road between s0 and s1 (m), half_width m each side of its
    centre line (default: the drivable carriageway)."""
    right = centre.polyline(2.0, -half_width, s0, s1)
    left = centre.polyline(2.0, half_width, s0, s1)
    return np.concatenate([right, left[::-1]], axis=0)


def _bounds(paths: list[np.ndarray]) -> tuple[float, float, float, float]:
    pts = np.concatenate(paths, axis=0)
    lo = pts.min(axis=0) - MARGIN
    hi = pts.max(axis=0) + MARGIN
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def make_straight(length: float = 300.0) -> WorldLayout:
    """A straight two-lanes-each-way road from s = -60 to s = +300 m with a zebra at s = 60 m."""
    ref = Path.build((ROAD_BACK, 0.0), 0.0, [("straight", length - ROAD_BACK)], s_start=ROAD_BACK)
    centre = ref.offset(CENTRE_OFFSET)
    surf, vmap = Surfaces(), VectorMap()
    _road(surf, vmap, centre, ROAD_BACK, length)
    for side in (-1, 1):
        vmap.add(centre.polyline(2.0, side * HALF_ROAD), "road_boundary")
    _zebra(surf, vmap, centre, 60.0)
    vmap.add_drivable(_carriageway(centre, ROAD_BACK, length))
    outer = [centre.polyline(5.0, side * (HALF_ROAD + PAVEMENT_WIDTH)) for side in (-1, 1)]
    return WorldLayout("straight", make_straight.__doc__, ref, {"straight": ref}, "straight", vmap,
                       _bounds(outer), surf, [_carriageway(centre, ROAD_BACK, length, PAVED_HALF)])


def make_curve(straight_before: float = 40.0, radius: float = 100.0, angle_deg: float = 90.0,
               straight_after: float = 120.0) -> WorldLayout:
    """Straight from s = -60 to s = 40 m, then a left bend of 100 m radius (reference line;
    centre line 98.25 m) over 90 degrees (157.1 m), then 120 m straight north; zebra at s = 20 m."""
    ref = Path.build((ROAD_BACK, 0.0), 0.0,
                     [("straight", straight_before - ROAD_BACK), ("arc", radius, math.radians(angle_deg)),
                      ("straight", straight_after)], s_start=ROAD_BACK)
    centre = ref.offset(CENTRE_OFFSET)
    surf, vmap = Surfaces(), VectorMap()
    _road(surf, vmap, centre, centre.s_start, centre.s_end)
    for side in (-1, 1):
        vmap.add(centre.polyline(2.0, side * HALF_ROAD), "road_boundary")
    _zebra(surf, vmap, centre, 20.0)
    vmap.add_drivable(_carriageway(centre, centre.s_start, centre.s_end))
    outer = [centre.polyline(5.0, side * (HALF_ROAD + PAVEMENT_WIDTH)) for side in (-1, 1)]
    return WorldLayout("curve", make_curve.__doc__, ref, {"straight": ref}, "straight", vmap,
                       _bounds(outer), surf, [_carriageway(centre, centre.s_start, centre.s_end, PAVED_HALF)])


JUNCTION_S = 60.0      # s of the crossing road's centre line on the reference line, m
CROSS_REACH = 150.0    # crossing road extends this far north and south of the main road, m
RIGHT_TURN_RADIUS = 12.0  # m, route `right` (rear-axle path)
LEFT_TURN_RADIUS = 15.0   # m, route `left`


def make_junction(length: float = 300.0) -> WorldLayout:
    """A four-way crossing: the main road (as `straight`) crossed at s = 60 m by a north-south
    two-lanes-each-way road (centre line x = 60 m). Junction box x 53..67, y -5.25..8.75 m
    (square kerb corners), stop lines 6 m before the box and zebras 1-5 m outside it on
    every arm. Routes: `straight`; `right` (12 m radius into the southbound lane next to the
    centre line, x = 58.25); `left` (15 m radius across the oncoming lanes into the
    northbound lane next to the centre line, x = 61.75)."""
    ref = Path.build((ROAD_BACK, 0.0), 0.0, [("straight", length - ROAD_BACK)], s_start=ROAD_BACK)
    main = ref.offset(CENTRE_OFFSET)  # centre line y = 1.75, s aligned with ref
    yc = CENTRE_OFFSET
    x_c = JUNCTION_S
    # The crossing road's centre line, heading north; its s is the world y.
    cross = Path.build((x_c, -CROSS_REACH), math.pi / 2, [("straight", 2 * CROSS_REACH)],
                       s_start=-CROSS_REACH)
    box = (x_c - HALF_ROAD, yc - HALF_ROAD, x_c + HALF_ROAD, yc + HALF_ROAD)  # x0, y0, x1, y1
    surf, vmap = Surfaces(), VectorMap()
    _road(surf, vmap, main, ROAD_BACK, length, gaps=[(box[0], box[2])])
    # The crossing road's asphalt skips the main road (already paved).
    _road(surf, vmap, cross, -CROSS_REACH, CROSS_REACH, gaps=[(box[1], box[3])], pave_gaps=True)
    # Stop lines and zebras on every arm (right-hand half for the stop line).
    for path, s_box_in, s_box_out in ((main, box[0], box[2]), (cross, box[1], box[3])):
        surf.strip("paint", path, s_box_in - 6.4, s_box_in - 6.0, -HALF_ROAD, 0.0, Z_PAINT, ds=1.0)
        surf.strip("paint", path, s_box_out + 6.0, s_box_out + 6.4, 0.0, HALF_ROAD, Z_PAINT, ds=1.0)
        _zebra(surf, vmap, path, s_box_in - 3.0)
        _zebra(surf, vmap, path, s_box_out + 3.0)
    x0, y0, x1, y1 = box
    corners = [
        [(ROAD_BACK, y0), (x0, y0), (x0, -CROSS_REACH)],
        [(ROAD_BACK, y1), (x0, y1), (x0, CROSS_REACH)],
        [(x1, CROSS_REACH), (x1, y1), (length, y1)],
        [(x1, -CROSS_REACH), (x1, y0), (length, y0)],
    ]
    for c in corners:
        vmap.add(_densify(np.array(c, dtype=float), 2.0), "road_boundary")
    vmap.add_drivable(_carriageway(main, ROAD_BACK, length))
    vmap.add_drivable(_carriageway(cross, -CROSS_REACH, CROSS_REACH))
    routes = {
        "straight": ref,
        "right": Path.build((ROAD_BACK, 0.0), 0.0, [
            ("straight", (x_c - LANE_WIDTH / 2 - RIGHT_TURN_RADIUS) - ROAD_BACK),
            ("arc", RIGHT_TURN_RADIUS, -math.pi / 2), ("straight", CROSS_REACH - RIGHT_TURN_RADIUS - 10.0)],
            s_start=ROAD_BACK),
        "left": Path.build((ROAD_BACK, 0.0), 0.0, [
            ("straight", (x_c + LANE_WIDTH / 2 - LEFT_TURN_RADIUS) - ROAD_BACK),
            ("arc", LEFT_TURN_RADIUS, math.pi / 2), ("straight", CROSS_REACH - LEFT_TURN_RADIUS - 10.0)],
            s_start=ROAD_BACK),
    }
    outer = [np.array([[ROAD_BACK, -CROSS_REACH], [length, CROSS_REACH]])]
    paved = [_carriageway(main, ROAD_BACK, length, PAVED_HALF),
             _carriageway(cross, -CROSS_REACH, CROSS_REACH, PAVED_HALF)]
    return WorldLayout("junction", make_junction.__doc__, ref, routes, "straight", vmap, _bounds(outer), surf,
                       paved)


def _densify(points: np.ndarray, ds: float) -> np.ndarray:
    """Resample a polyline (P, 2) so that consecutive points are at most ds m apart."""
    out = [points[0]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / ds)))
        for k in range(1, n + 1):
            out.append(a + (b - a) * k / n)
    return np.array(out)


LAYOUTS = {"straight": make_straight, "curve": make_curve, "junction": make_junction}
