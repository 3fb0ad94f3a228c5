"""Search a tracker's weights over the maneuver set (seeded, budgeted).

Objective (lower is better), over the maneuver set M (each run on the plant, fed like
the closed loop):
    J = mean_{m in M} [ lateral_rms_m + 0.1 speed_rms_mps + 0.005 steer_rate_peak_radps
                        + 1.0 * (fraction of steps in fallback) ]
Search: a (1+1) evolution strategy in log-parameter space (Rechenberg's 1/5 success
rule for the step size), starting from the current config, seeded, stopped after
`max_trials` evaluations or `budget_s` seconds of wall time, whichever comes first.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from controllers import build_tracker
from controllers.config import parse_config
from controllers.harness import run_tracking
from controllers.interface import Plant
from controllers.maneuvers import build_maneuver, maneuver_origin

DEFAULT_SET: tuple[tuple[str, float], ...] = (
    ("double_lane_change", 15.0), ("slalom", 12.0), ("stop_and_go", 10.0), ("curve", 15.0),
    ("hard_stop", 15.0))

# dotted config field -> (low, high), searched in log space
SEARCH_SPACES: dict[str, dict[str, tuple[float, float]]] = {
    "mpc": {f"weights.{k}": v for k, v in {
        "lateral": (0.5, 500.0), "longitudinal": (0.05, 100.0), "heading": (0.1, 500.0),
        "speed": (0.05, 100.0), "steer": (0.001, 50.0), "accel": (0.001, 10.0),
        "steer_rate": (0.001, 50.0), "jerk": (0.0005, 5.0), "terminal": (0.5, 20.0)}.items()},
    "pure_pursuit": {"lookahead_min_m": (1.0, 15.0), "lookahead_gain_s": (0.05, 2.0),
                     "latency_comp_s": (0.001, 0.3), "speed.kp": (0.2, 5.0), "speed.k_station": (0.05, 3.0)},
    "stanley": {"k_gain": (0.1, 10.0), "k_soft_mps": (0.2, 10.0), "k_yaw_rate": (0.001, 1.0),
                "latency_comp_s": (0.001, 0.3), "speed.kp": (0.2, 5.0), "speed.k_station": (0.05, 3.0)},
}
SEARCH_SPACES["nmpc"] = SEARCH_SPACES["mpc"]


def _get(data: dict, dotted: str) -> float:
    for part in dotted.split(".")[:-1]:
        data = data[part]
    return float(data[dotted.split(".")[-1]])


def _set(data: dict, dotted: str, value: float) -> None:
    parts = dotted.split(".")
    for part in parts[:-1]:
        data = data.setdefault(part, {})
    data[parts[-1]] = value


def objective(metrics_list: list[dict[str, Any]]) -> float:
    terms = []
    for m in metrics_list:
        fallback = m["fallback_steps"] / max(1, m["steps"])
        value = m["lateral_rms_m"] + 0.1 * m["speed_rms_mps"] + 0.005 * m["steer_rate_peak_radps"] + fallback
        terms.append(value if math.isfinite(value) else 1e3)
    return float(np.mean(terms))


def evaluate(name: str, config: Any, plant: Plant, maneuvers=DEFAULT_SET) -> tuple[float, dict[str, Any]]:
    results = {}
    for maneuver, speed in maneuvers:
        traj = build_maneuver(maneuver, speed).transformed(*maneuver_origin(maneuver))
        metrics, _ = run_tracking(plant, build_tracker(name, config=config), traj)
        results[f"{maneuver}@{speed:g}"] = {k: metrics[k] for k in (
            "lateral_rms_m", "lateral_max_m", "heading_rms_rad", "speed_rms_mps", "steer_rate_peak_radps",
            "fallback_steps", "steps", "solve_ms_p50")}
    return objective(list(results.values())), results


def tune(name: str, base_config: Any, plant: Plant, seed: int = 0, max_trials: int = 60,
         budget_s: float = 300.0, maneuvers=DEFAULT_SET,
         log: Callable[[str], None] = lambda s: None) -> tuple[Any, dict[str, Any]]:
    """(best config, figures) after a seeded (1+1)-ES over SEARCH_SPACES[name]."""
    space = SEARCH_SPACES[name]
    rng = np.random.default_rng(seed)
    base = base_config.model_dump(mode="json")
    keys = list(space)
    lo = np.log([space[k][0] for k in keys])
    hi = np.log([space[k][1] for k in keys])
    x = np.clip(np.log([max(_get(base, k), 1e-9) for k in keys]), lo, hi)

    def config_of(vec: np.ndarray) -> Any:
        data = base_config.model_dump(mode="json")
        for k, v in zip(keys, np.exp(vec), strict=True):
            _set(data, k, float(v))
        data.pop("tuned", None)
        return parse_config(name, data, "<tuning>")

    start = time.perf_counter()
    best_cfg = config_of(x)
    best_j, best_res = evaluate(name, best_cfg, plant, maneuvers)
    initial_j = best_j
    log(f"[tune] trial 0 (start): J = {best_j:.4f}")
    sigma = 0.6
    trials = 1
    successes: list[bool] = []
    while trials < max_trials and time.perf_counter() - start < budget_s:
        cand = np.clip(x + sigma * rng.standard_normal(len(keys)), lo, hi)
        cfg = config_of(cand)
        j, res = evaluate(name, cfg, plant, maneuvers)
        trials += 1
        ok = j < best_j
        successes.append(ok)
        if ok:
            x, best_j, best_cfg, best_res = cand, j, cfg, res
        if len(successes) >= 10:      # 1/5 success rule
            rate = sum(successes[-10:]) / 10
            sigma *= 1.5 if rate > 0.2 else 0.8
            sigma = float(np.clip(sigma, 0.05, 1.5))
            successes.clear()
        log(f"[tune] trial {trials - 1}: J = {j:.4f} (best {best_j:.4f}, sigma {sigma:.2f})")
    figures = {"objective": "mean over maneuvers of lateral_rms_m + 0.1 speed_rms_mps "
                            "+ 0.005 steer_rate_peak_radps + fallback fraction",
               "objective_value": best_j, "initial_objective_value": initial_j, "trials": trials,
               "seed": seed, "budget_s": budget_s, "wall_s": time.perf_counter() - start,
               "maneuvers": best_res}
    data = best_cfg.model_dump(mode="json")
    data["tuned"] = figures
    return parse_config(name, data, "<tuned>"), figures
