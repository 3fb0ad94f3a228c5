"""bridgead.planar's box geometry: overlap and gap of quadrilaterals, one pair and many.

The campaigns record gaps and times to collision computed with these, so the vectorised
forms must give bitwise the values of the plain one-edge-at-a-time form (written out
here as the reference), not merely close ones."""

from __future__ import annotations

import numpy as np
import pytest

from bridgead.planar import corners_distance, corners_overlap, corners_overlap_many, rectangle


def _overlap_one_axis_at_a_time(a: np.ndarray, b: np.ndarray) -> bool:
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for n in np.stack([-edges[:, 1], edges[:, 0]], axis=1):
            pa, pb = a @ n, b @ n
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def _distance_one_edge_at_a_time(a: np.ndarray, b: np.ndarray) -> float:
    if _overlap_one_axis_at_a_time(a, b):
        return 0.0
    d = np.inf
    for p, q in ((a, b), (b, a)):
        for i in range(4):
            s, e = q[i], q[(i + 1) % 4]
            ab = e - s
            t = np.clip((p - s) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
            d = min(d, float(np.linalg.norm(p - (s + t[:, None] * ab), axis=1).min()))
    return d


def _random_pairs(n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Car-sized boxes around world coordinates like the campaigns' (tens to hundreds of m),
    from far apart to touching and crossed."""
    rng = np.random.default_rng(seed)
    pairs = []
    for _ in range(n):
        c = rng.normal(size=2) * rng.choice([1.0, 10.0, 100.0]) + 150.0
        d = rng.normal(size=2) * rng.choice([0.5, 2.0, 5.0, 20.0])
        a = rectangle(*c, rng.uniform(1, 6), rng.uniform(0.5, 2.5), rng.uniform(-4, 4))
        b = rectangle(*(c + d), rng.uniform(1, 6), rng.uniform(0.5, 2.5), rng.uniform(-4, 4))
        pairs.append((a, b))
    return pairs


def test_overlap_and_gap_are_bitwise_those_of_the_one_at_a_time_form():
    pairs = _random_pairs(1500, seed=3)
    overlaps = [corners_overlap(a, b) for a, b in pairs]
    assert overlaps == [_overlap_one_axis_at_a_time(a, b) for a, b in pairs]
    assert 0 < sum(overlaps) < len(pairs)  # both answers occur
    gaps = [corners_distance(a, b) for a, b in pairs]
    assert gaps == [_distance_one_edge_at_a_time(a, b) for a, b in pairs]  # ==, not approx
    assert all(type(g) is float for g in gaps)


def test_overlap_many_answers_each_pair_as_corners_overlap():
    pairs = _random_pairs(300, seed=5)
    a = np.stack([p[0] for p in pairs])
    b = np.stack([p[1] for p in pairs])
    many = corners_overlap_many(a, b)
    assert many.shape == (300,)
    assert many.tolist() == [corners_overlap(x, y) for x, y in pairs]
    # one box against boxes moved on in time (the time-to-collision form), broadcast
    steps = np.arange(0.0, 1.0, 0.1)[:, None, None]
    moving = b[0] + np.array([3.0, -1.0]) * steps
    assert corners_overlap_many(a[0], moving).tolist() == [corners_overlap(a[0], m) for m in moving]


def test_known_gaps_and_overlaps():
    ego = rectangle(0.0, 0.0, 4.0, 2.0, 0.0)
    assert corners_distance(ego, rectangle(10.0, 0.0, 4.0, 2.0, 0.0)) == pytest.approx(6.0)
    assert corners_distance(ego, rectangle(0.0, 5.0, 4.0, 2.0, 0.0)) == pytest.approx(3.0)
    assert corners_distance(ego, rectangle(1.0, 0.5, 4.0, 2.0, 0.3)) == 0.0
    # a crossed overlap (no corner inside the other box) is still an overlap
    assert corners_overlap(rectangle(0.0, 0.0, 10.0, 1.0, 0.0), rectangle(0.0, 0.0, 10.0, 1.0, np.pi / 2))
    # corner to corner across the diagonal
    diag = rectangle(4.0 + 3.0, 2.0 + 4.0, 4.0, 2.0, 0.0)
    assert corners_distance(ego, diag) == pytest.approx(5.0)
