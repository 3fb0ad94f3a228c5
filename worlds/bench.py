"""The `worlds` section of `bridgead bench`: physics steps per second and six-camera
render time at 704x256 (medians of many repetitions)."""

from __future__ import annotations

import os
import statistics
import time

from controllers.interface import Actuation

RENDER_SIZE = (704, 256)


def _traffic(n: int):
    from worlds import ActorSpec

    kinds = ("car", "truck", "bus", "motorcycle", "cyclist", "pedestrian")
    specs = []
    for i in range(n):
        s0 = 20.0 + 15.0 * i
        lane = (3.5, 7.0, -3.5)[i % 3]
        sign = -1.0 if lane > 0 else 1.0
        specs.append(ActorSpec(kinds[i % len(kinds)], [(0.0, s0, lane), (20.0, s0 + sign * 80.0, lane)]))
    return specs


def physics_steps_per_s(n_actors: int, steps: int, repeats: int) -> float:
    """Median physics steps per second of the ego at 12 m/s, with n moving actors."""
    from worlds import build_world

    world = build_world("straight", actors=_traffic(n_actors), ego_speed=12.0, render_size=None)
    act = Actuation(0.0, 0.0)
    rates = []
    for _ in range(repeats):
        world.reset()
        t0 = time.perf_counter()
        for _ in range(steps):
            world.step(act)
        rates.append(steps / (time.perf_counter() - t0))
    return statistics.median(rates)


def render_figures(repeats: int) -> dict:
    """Median ms per six-camera frame set, its split, the naive loop and the GL start-up."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from worlds import build_world
    from worlds.render import preload_torch

    t0 = time.perf_counter()
    preload_torch()  # the renderer does this before its first GL context; timed on its own
    torch_s = time.perf_counter() - t0
    world = build_world("junction", actors=_traffic(10), ego_speed=12.0, render_size=RENDER_SIZE)
    t0 = time.perf_counter()
    world.render()
    first = time.perf_counter() - t0
    renderer = world._renderer
    act = Actuation(0.0, 0.0)
    times, cpu, naive = [], [], []
    split: dict[str, float] = {}
    load_before = os.getloadavg()[0]
    for _ in range(repeats):
        for _ in range(25):  # 50 ms of simulation between frame sets, as a closed loop would
            world.step(act)
        t0, c0 = time.perf_counter(), time.process_time()
        world.render()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)  # all threads of this process (llvmpipe's too)
        t0 = time.perf_counter()
        renderer.render(split)
        t1 = time.perf_counter()
        renderer.render_naive()
        naive.append(time.perf_counter() - t1)
        times.append(t1 - t0)
    world.close()
    # A campaign builds a world per run: the next world's build and first frame.
    t0 = time.perf_counter()
    nxt = build_world("junction", actors=_traffic(10), ego_speed=12.0, render_size=RENDER_SIZE)
    t1 = time.perf_counter()
    nxt.render()
    t2 = time.perf_counter()
    nxt.close()
    n = 2 * repeats
    return {
        "render_ms_per_frame_set": 1000 * statistics.median(times),
        "render_ms_per_frame_set_min": 1000 * min(times),
        "render_ms_per_frame_set_p90": 1000 * sorted(times)[int(0.9 * (n - 1))],
        "render_cpu_ms_per_frame_set": 1000 * statistics.median(cpu),
        "render_naive_loop_ms_per_frame_set": 1000 * statistics.median(naive),
        "load_average_1min": load_before,
        "render_update_scene_ms": 1000 * split.get("update_scene", 0.0) / repeats,
        "render_mjr_render_six_ms": 1000 * split.get("mjr_render", 0.0) / repeats,
        "render_read_pixels_ms": 1000 * split.get("read_pixels", 0.0) / repeats,
        "render_first_frame_s": first,          # GL context, upload, first frame
        "render_torch_preload_s": torch_s,     # import torch, torch._dynamo (once per process)
        "world_build_next_s": t1 - t0,         # build_world of a further world in the process
        "render_first_frame_next_world_s": t2 - t1,
        "render_size": f"{RENDER_SIZE[0]}x{RENDER_SIZE[1]}",
    }


def section(quick: bool) -> dict:
    repeats = 5 if quick else 15
    out = {
        "physics_steps_per_s": physics_steps_per_s(0, 2000 if quick else 5000, repeats),
        "physics_steps_per_s_10_actors": physics_steps_per_s(10, 2000 if quick else 5000, repeats),
    }
    out.update(render_figures(10 if quick else 40))
    return out
