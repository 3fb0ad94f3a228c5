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
