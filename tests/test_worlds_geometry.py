"""Road geometry, layouts and vector maps of the named worlds."""

import math

import numpy as np
import pytest

from worlds import WORLD_NAMES, WorldError, build_world
from worlds.geometry import Path
from worlds.layouts import LAYOUTS


def test_straight_path_round_trip():
    p = Path.build((0.0, 0.0), 0.3, [("straight", 50.0)])
    for s, l in [(0.0, 0.0), (10.0, 2.0), (49.0, -3.5), (70.0, 1.0), (-5.0, 0.5)]:
        xy = p.position(s, l)
        s2, l2 = p.local_coordinates(xy)
        assert s2 == pytest.approx(s, abs=1e-9) and l2 == pytest.approx(l, abs=1e-9)
    assert p.heading_at(20.0) == pytest.approx(0.3)


def test_arc_path_geometry():
    # 90 degree left bend of radius 100 m after 40 m of straight.
    p = Path.build((0.0, 0.0), 0.0, [("straight", 40.0), ("arc", 100.0, math.pi / 2), ("straight", 20.0)])
    assert p.length == pytest.approx(40.0 + 50.0 * math.pi + 20.0)
    end_arc = p.position(40.0 + 50.0 * math.pi)
    assert end_arc == pytest.approx([140.0, 100.0], abs=1e-9)
    assert p.heading_at(40.0 + 25.0 * math.pi) == pytest.approx(math.pi / 4)
    # Left offset on a left bend lies towards the centre (40, 100).
    mid = p.position(40.0 + 25.0 * math.pi, 5.0)
    assert np.hypot(mid[0] - 40.0, mid[1] - 100.0) == pytest.approx(95.0)
    for s, l in [(60.0, 3.0), (100.0, -4.0), (150.0, 7.0), (200.0, 1.0)]:
        s2, l2 = p.local_coordinates(p.position(s, l))
        assert (s2, l2) == pytest.approx((s, l), abs=1e-6)


def test_offset_path_is_parallel():
    p = Path.build((0.0, 0.0), 0.0, [("straight", 10.0), ("arc", 50.0, -math.pi / 3)])
    q = p.offset(1.75)
    for s in np.linspace(0.0, p.length, 13):
        xy = p.position(s, 1.75)
        _, l = q.local_coordinates(xy)
        assert abs(l) < 1e-6


def test_every_world_has_its_layout():
    assert set(WORLD_NAMES) >= {"straight", "curve", "junction"}
    for name in WORLD_NAMES:
        lay = LAYOUTS[name]()
        assert lay.reference_line.position(0.0) == pytest.approx([0.0, 0.0])
        assert set(lay.map.classes) == {"lane_divider", "road_boundary", "ped_crossing"}
        # The ego lane and the lane beside it are drivable; the pavement is not.
        pts = [lay.reference_line.position(s, l) for s in (0.0, 30.0) for l in (0.0, -3.5, 3.5, 7.0)]
        assert lay.map.is_drivable(np.array(pts)).all()
        off = [lay.reference_line.position(s, l) for s in (0.0, 30.0) for l in (-6.5, 10.0)]
        assert not lay.map.is_drivable(np.array(off)).any()


def test_lane_layout_of_straight_world():
    lay = LAYOUTS["straight"]()
    dividers = [p for p, c in zip(lay.map.polylines, lay.map.classes, strict=True) if c == "lane_divider"]
    ys = sorted({round(float(p[0, 1]), 3) for p in dividers})
    assert ys == [-1.75, 1.75, 5.25]  # ego outer/inner divider, centre line, oncoming divider
    edges = sorted(round(float(p[0, 1]), 3) for p, c in zip(lay.map.polylines, lay.map.classes, strict=True)
                   if c == "road_boundary")
    assert edges == [-5.25, 8.75]


def test_curve_world_bend_radius():
    lay = LAYOUTS["curve"]()
    ref = lay.reference_line
    # Heading changes at a constant rate 1 / R on the bend, R >= 80 m.
    s0, s1 = 60.0, 120.0
    rate = (ref.heading_at(s1) - ref.heading_at(s0)) / (s1 - s0)
    assert rate > 0 and 1.0 / rate >= 80.0
    assert ref.heading_at(10.0) == pytest.approx(0.0)


def test_junction_routes_end_in_the_right_lanes():
    lay = LAYOUTS["junction"]()
    right, left = lay.routes["right"], lay.routes["left"]
    assert right.heading_at(right.s_end) == pytest.approx(-math.pi / 2)
    assert left.heading_at(left.s_end) == pytest.approx(math.pi / 2)
    # Right turn: southbound lane next to the centre line (x = 60 - 1.75).
    assert right.position(right.s_end)[0] == pytest.approx(58.25)
    # Left turn crosses the oncoming lanes into the northbound lane next to the centre line.
    assert left.position(left.s_end)[0] == pytest.approx(61.75)
    for r in (left, right):
        pts = r.polyline(1.0, 0.0, 0.0, r.s_end)
        assert lay.map.is_drivable(pts).all()
    # The crossing centre is at s = 60 on the reference line.
    assert lay.map.is_drivable(np.array([[60.0, 40.0], [60.0, -40.0]])).all()


def test_bad_world_and_route_names():
    with pytest.raises(WorldError, match="unknown world 'mars'"):
        build_world("mars", render_size=None)
    with pytest.raises(WorldError, match="no route 'left'"):
        build_world("straight", route="left", render_size=None)
    with pytest.raises(WorldError, match="ego_speed"):
        build_world("straight", ego_speed=float("nan"), render_size=None)


def test_ground_truth_map_in_ego_frame():
    w = build_world("straight", ego_speed=0.0, render_size=None)
    gt = w.ground_truth()
    assert len(gt.map_polylines) == len(gt.map_classes) > 0
    for line in gt.map_polylines:
        assert np.all(np.abs(line[:, 0]) <= 60.0 + 1e-9)
    centre = [p for p, c in zip(gt.map_polylines, gt.map_classes, strict=True)
              if c == "lane_divider" and abs(p[0, 1] - 1.75) < 1e-6]
    assert centre, "the centre line is at y = +1.75 m in the ego frame at the start"


@pytest.mark.parametrize("route", ["straight", "left", "right"])
def test_ego_footprint_stays_on_the_road_along_junction_routes(route):
    from controllers.interface import VehicleState
    w = build_world("junction", route=route, render_size=None)
    for s in np.arange(0.0, w.route.s_end - 5.0, 2.0):
        p = w.route.position(s)
        w.place_ego(VehicleState(float(p[0]), float(p[1]), w.route.heading_at(s), 0.0))
        assert not w.is_offroad(), f"route {route} leaves the road at s = {s}"
