"""The hot paths rewritten for speed give exactly the values of the operations they replace
(the campaign rows were checked bitwise the same; these pin the pieces)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from bridgead.model.backbone import StemMaxPool
from campaigns.planners.numeric import clip

SHAPES = [(6, 16, 48, 128), (2, 3, 47, 31), (1, 1, 5, 5), (1, 2, 2, 3), (3, 4, 1, 1)]


@pytest.mark.parametrize("shape", SHAPES)
def test_the_stem_pool_equals_max_pool2d(shape):
    x = torch.randn(*shape, generator=torch.Generator().manual_seed(0))
    x[0, 0, 0, 0] = float("nan")                       # NaN propagates as the pool's does
    with torch.no_grad():
        fast = StemMaxPool()(x)
    ref = F.max_pool2d(x, 3, 2, 1)
    assert fast.shape == ref.shape
    assert torch.equal(torch.isnan(fast), torch.isnan(ref))
    assert torch.equal(torch.nan_to_num(fast), torch.nan_to_num(ref))


def test_the_stem_pool_is_the_pool_itself_under_autograd():
    x = torch.randn(1, 2, 6, 6, requires_grad=True)
    StemMaxPool()(x).sum().backward()
    ref = x.detach().clone().requires_grad_(True)
    F.max_pool2d(ref, 3, 2, 1).sum().backward()
    assert torch.equal(x.grad, ref.grad)


def test_clip_is_np_clip_signed_zeros_and_nan_included():
    values = np.array([-0.0, 0.0, -1.0, 2.0, 0.5, np.nan, -np.inf, np.inf])
    for lo, hi in [(0.0, 1.0), (-0.0, 0.0), (-1.0, -0.5)]:
        fast, ref = clip(values, lo, hi), np.clip(values, lo, hi)
        assert np.array_equal(fast, ref, equal_nan=True)
        assert np.array_equal(np.signbit(fast), np.signbit(ref))
        for v in values:
            assert np.array_equal(clip(v, lo, hi), np.clip(v, lo, hi), equal_nan=True)
            assert np.signbit(clip(v, lo, hi)) == np.signbit(np.clip(v, lo, hi))
    assert np.signbit(clip(-0.0, 0.0, 1.0)) and not np.signbit(np.minimum(np.maximum(-0.0, 0.0), 1.0))


def test_the_target_gap_bound_never_changes_the_least_gap(monkeypatch):
    """_target_gap leaves a gap unmeasured only where its centre-distance bound shows it
    cannot beat the best so far: over a sweep of poses (touching, near, far, rotated) the
    running minimum is bitwise the one of measuring every gap."""
    from types import SimpleNamespace

    import campaigns.runner as runner
    from bridgead.planar import rectangle

    measured = []
    exact = runner.corners_distance
    monkeypatch.setattr(runner, "corners_distance", lambda a, b: measured.append(1) or exact(a, b))
    ego_len, ego_wid = 4.7, 1.9
    footprint = rectangle(0.0, 0.0, ego_len, ego_wid, 0.0)
    reach = (footprint.mean(axis=0), 0.5 * float(np.hypot(ego_len, ego_wid)))
    rng = np.random.default_rng(0)
    best_all, best_bound, n = None, None, 400
    for _ in range(n):
        x, y = rng.uniform(-12, 12), rng.uniform(-6, 6)
        actor = SimpleNamespace(actor_id=1, x=x, y=y, length=4.5, width=1.8, yaw=rng.uniform(-np.pi, np.pi))
        best_all = runner._target_gap(footprint, [actor], 1, best_all)
        best_bound = runner._target_gap(footprint, [actor], 1, best_bound, reach)
        assert best_bound == best_all
    assert len(measured) < 2 * n - 100 and best_all == 0.0   # the bound skipped; some poses overlapped
