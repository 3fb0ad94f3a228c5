"""NeuroNCAP score and its aggregation (DESIGN.md, "Scoring"; NeuroNCAP supplement).

NNS of a run = 5 without collision, else 4 * max(0, 1 - v_i / v_r), with v_i the impact
speed (norm of the relative velocity at first contact) and v_r the reference impact
speed of the `no_action` run of the same draw. Aggregation: mean over runs per scenario,
mean over scenarios per family, overall = mean of the family means over the threat
families present. Collision rate and progress aggregate the same way.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping
from typing import Any

from campaigns.schema import THREAT_TYPES


def nns(collided: bool, v_i: float | None, v_r: float | None) -> float:
    """The NeuroNCAP score of one threat run."""
    if not collided:
        return 5.0
    if v_i is None or v_r is None or not math.isfinite(v_i) or not math.isfinite(v_r):
        raise ValueError(f"a collided run needs finite impact and reference speeds (v_i={v_i}, v_r={v_r})")
    if v_r <= 0:
        raise ValueError(f"reference impact speed must be positive (v_r={v_r})")
    return 4.0 * max(0.0, 1.0 - v_i / v_r)


def _mean(values: Iterable[float | None]) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return sum(vals) / len(vals) if vals else None


def _scenario_figures(rows: list[Mapping[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if r.get("status") == "ok"]
    is_threat = bool(rows) and rows[0]["type"] in THREAT_TYPES
    return {
        "type": rows[0]["type"] if rows else None,
        "runs": len(ok),
        "errors": len(rows) - len(ok),
        "nns": _mean(r.get("nns") for r in ok) if is_threat else None,
        "collision_rate": _mean(float(bool(r.get("collided"))) for r in ok) if ok else None,
        "progress": _mean(r.get("progress") for r in ok),
        "mean_v_i": _mean(r.get("v_i") for r in ok if r.get("collided")),
        "mean_v_r": _mean(r.get("v_r") for r in ok),
        "redraws": sum(int(r.get("redraws") or 0) for r in ok),
    }


def aggregate(rows: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Scenario, family and overall figures from run rows (dicts with at least
    scenario_id, type, status, collided, nns, progress)."""
    by_scenario_rows: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for r in rows:
        by_scenario_rows[r["scenario_id"]].append(r)
    by_scenario = {sid: _scenario_figures(rs) for sid, rs in by_scenario_rows.items()}

    by_type: dict[str, dict[str, Any]] = {}
    families: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for fig in by_scenario.values():
        families[fig["type"]].append(fig)
    for fam, figs in families.items():
        scored = [f for f in figs if f["runs"] > 0]   # a scenario with only errors has no mean
        by_type[fam] = {
            "nns": _mean(f["nns"] for f in scored) if fam in THREAT_TYPES else None,
            "collision_rate": _mean(f["collision_rate"] for f in scored),
            "progress": _mean(f["progress"] for f in scored),
            "runs": sum(f["runs"] for f in figs),
            "errors": sum(f["errors"] for f in figs),
            "scenarios": len(figs),
        }
    threat = [by_type[f] for f in THREAT_TYPES if f in by_type]
    all_rows = [r for rs in by_scenario_rows.values() for r in rs]
    n_err = sum(1 for r in all_rows if r.get("status") != "ok")
    return {
        "nns": _mean(t["nns"] for t in threat),
        "collision_rate": _mean(t["collision_rate"] for t in threat),
        # Progress over every family (control included): it is what NNS cannot see.
        "progress": _mean(t["progress"] for t in by_type.values()),
        "runs": len(all_rows) - n_err,
        "errors": n_err,
        "by_type": by_type,
        "by_scenario": by_scenario,
    }
