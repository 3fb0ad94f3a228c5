"""Numeric helpers of the planners' hot paths."""

from __future__ import annotations

import numpy as np

# np.clip's own ufunc, called without np.clip's Python dispatch (about 3 us a call; the
# expert clips hundreds of times a plan): the same values, signed zeros and NaN included,
# which np.minimum(np.maximum(...)) does not keep (np.clip(-0.0, 0.0, 1) is -0.0, the
# maximum 0.0). Falls back to np.clip where numpy keeps its ufuncs elsewhere.
clip = getattr(getattr(np, "_core", None), "umath", np).clip
