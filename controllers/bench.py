"""The `controllers` section of `bridgead bench`: MPC step time against the IPOPT NMPC,
and tracking error per controller on the double lane change at 15 m/s, measured side by
side in one run on the physical car.

The step time is what `TrackerStepInfo.solve_ms` reports for the MPC: linearise (one
CasADi rollout with Jacobians) + QP update + OSQP solve + reading the solution; for the
NMPC the whole IPOPT call. It is wall time; `*_cpu_ms_*` are the same steps in CPU time
of the process (all its threads), which leaves out time spent preempted on a busy
machine. Both are taken over every control step of closed-loop runs
of the same maneuvers, so they see the same states and references.

The plant is the physical MuJoCo car, handed in by the caller (`bridgead bench`, the top
of the stack): `controllers` does not import `worlds`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from controllers import build_tracker
from controllers.harness import run_tracking
from controllers.interface import Plant
from controllers.maneuvers import build_maneuver, maneuver_origin

TIMING_SET = (("double_lane_change", 15.0), ("curve", 15.0), ("slalom", 10.0), ("hard_stop", 15.0))


def section(plant_factory: Callable[[], Plant], quick: bool = False) -> dict:
    plant = plant_factory()
    # time the compiled linearisation (a cold build compiles it in the background first)
    compiled = build_tracker("mpc").wait_compiled(timeout=600)
    timing_set = TIMING_SET[:2] if quick else TIMING_SET
    repeats = 1 if quick else 2
    figures: dict[str, float | int | str] = {}
    step_ms: dict[str, list[float]] = {"mpc": [], "nmpc": []}
    cpu_ms: dict[str, list[float]] = {"mpc": [], "nmpc": []}
    for _rep in range(repeats):
        for maneuver, speed in timing_set:
            traj = build_maneuver(maneuver, speed).transformed(*maneuver_origin(maneuver))
            for name in ("mpc", "nmpc"):
                _, log = run_tracking(plant, build_tracker(name), traj)
                step_ms[name] += log.solve_ms[1:]        # the first step pays one-off set-up costs
                cpu_ms[name] += log.cpu_ms[1:]
    mpc = np.asarray(step_ms["mpc"])
    nmpc = np.asarray(step_ms["nmpc"])
    figures["mpc_step_ms_p50"] = float(np.percentile(mpc, 50))
    figures["mpc_step_ms_p99"] = float(np.percentile(mpc, 99))
    figures["nmpc_step_ms_p50"] = float(np.percentile(nmpc, 50))
    figures["nmpc_step_ms_p99"] = float(np.percentile(nmpc, 99))
    figures["mpc_speedup_vs_nmpc"] = figures["nmpc_step_ms_p50"] / figures["mpc_step_ms_p50"]
    figures["mpc_timing_steps"] = int(mpc.size)
    # the same steps in CPU time of the process (what a step costs when not preempted)
    figures["mpc_step_cpu_ms_p50"] = float(np.percentile(cpu_ms["mpc"], 50))
    figures["mpc_step_cpu_ms_p99"] = float(np.percentile(cpu_ms["mpc"], 99))
    figures["nmpc_step_cpu_ms_p50"] = float(np.percentile(cpu_ms["nmpc"], 50))
    figures["mpc_speedup_vs_nmpc_cpu"] = figures["nmpc_step_cpu_ms_p50"] / figures["mpc_step_cpu_ms_p50"]
    traj = build_maneuver("double_lane_change", 15.0).transformed(*maneuver_origin("double_lane_change"))
    for name in ("mpc", "nmpc", "pure_pursuit", "stanley"):
        metrics, _ = run_tracking(plant, build_tracker(name), traj)
        figures[f"{name}_dlc15_lateral_rms_m"] = metrics["lateral_rms_m"]
        figures[f"{name}_dlc15_lateral_max_m"] = metrics["lateral_max_m"]
        figures[f"{name}_dlc15_fallback_steps"] = metrics["fallback_steps"]
    figures["mpc_vs_nmpc_lateral_rms_ratio"] = (figures["mpc_dlc15_lateral_rms_m"]
                                                / figures["nmpc_dlc15_lateral_rms_m"])
    figures["mpc_linearisation_compiled"] = bool(compiled)
    figures["plant"] = type(plant).__name__
    return figures
