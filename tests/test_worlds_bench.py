"""The `worlds` bench section runs and reports its figures (timings are not asserted)."""

import math

from worlds.bench import physics_steps_per_s, render_figures


def test_physics_figures():
    for n in (0, 10):
        rate = physics_steps_per_s(n, steps=50, repeats=1)
        assert math.isfinite(rate) and rate > 0


def test_render_figures_keys():
    fig = render_figures(repeats=1)
    for key in ("render_ms_per_frame_set", "render_cpu_ms_per_frame_set",
                "render_naive_loop_ms_per_frame_set", "render_first_frame_s"):
        assert fig[key] > 0
    assert fig["render_size"] == "704x256"
