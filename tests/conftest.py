"""Shared test setup: headless rendering and torch's lazily imported parts loaded first.

MUJOCO_GL must be set before mujoco is imported. torch and torch._dynamo are imported
before any MuJoCo EGL context exists (DESIGN.md, known pitfalls).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import torch  # noqa: E402,F401
import torch._dynamo  # noqa: E402,F401
