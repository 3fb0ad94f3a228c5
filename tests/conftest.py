"""Shared test setup: headless rendering, torch's lazily imported parts loaded first, and
the fixtures every module gets.

MUJOCO_GL must be set before mujoco is imported. torch and torch._dynamo are imported
before any MuJoCo EGL context exists (DESIGN.md, known pitfalls). Helpers that tests call
by name live beside this file: model_rig.py (synthetic model inputs and observations),
pipeline_data.py (the cached tiny dataset and checkpoint), keyframes.py.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402
import torch  # noqa: E402
import torch._dynamo  # noqa: E402,F401


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tests run torch on one thread (restored after): on a shared, loaded 2-core machine two
    OpenMP threads per process oversubscribe the cores and run many times slower."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(autouse=True, scope="session")
def reference_cache_in_tmp(tmp_path_factory):
    """The suite's reference cache (campaigns.references) is a temporary DIR, never the
    user's: set for this process and inherited by its workers and subprocesses."""
    from campaigns.references import CACHE_ENV
    before = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(tmp_path_factory.mktemp("reference_cache"))
    yield
    if before is None:
        os.environ.pop(CACHE_ENV, None)
    else:
        os.environ[CACHE_ENV] = before
