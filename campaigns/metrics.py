"""NeuroNCAP score and its aggregation (DESIGN.md, "Scoring"; NeuroNCAP, Ljungbergh et al.
2024, and its code atonderski/neuro-ncap).

NNS of a run = 5 without collision, else 4 * max(0, 1 - v_i / v_r), with v_i the impact
speed (norm of the relative velocity at first contact) and v_r the reference impact
speed of the `no_action` run of the same draw. Aggregation as NeuroNCAP: mean over runs
per scenario, mean over scenarios per family, and `nns` = the mean of the stationary,
frontal and side family means (NeuroNCAP's three families). Beside it: `nns_vru` (the
testbed's pedestrian and cyclist family) and `nns_all` (the mean over every threat family
present). Collision rate aggregates the same way (`collision_rate`, `_vru`, `_all`).

Errors: a campaign with error rows (or runs not yet run) is incomplete, and its scores
are None unless partial figures are asked for (`allow_incomplete`). Partial figures
count an error row as the worst outcome of its family (a collision scoring NNS 0, no
progress), so that an error never improves a score.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping
from typing import Any

from campaigns.schema import THREAT_TYPES

# NeuroNCAP's families: its score is their mean.
NEURONCAP_TYPES: tuple[str, ...] = ("stationary", "frontal", "side")
# Headline figures: name -> (family figure, families averaged; None = every threat family present)
HEADLINE: dict[str, tuple[str, tuple[str, ...] | None]] = {
    "nns": ("nns", NEURONCAP_TYPES),
    "nns_vru": ("nns", ("vru",)),
    "nns_all": ("nns", None),
    "collision_rate": ("collision_rate", NEURONCAP_TYPES),
    "collision_rate_vru": ("collision_rate", ("vru",)),
    "collision_rate_all": ("collision_rate", None),
}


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


def _worst_case(row: Mapping[str, Any]) -> dict[str, Any]:
    """An error row as partial figures count it: the worst outcome of its family."""
    threat = row["type"] in THREAT_TYPES
    return {**row, "collided": threat, "nns": 0.0 if threat else None, "progress": 0.0, "v_i": None}


def _scenario_figures(rows: list[Mapping[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if r.get("status") == "ok"]
    scored = [r if r.get("status") == "ok" else _worst_case(r) for r in rows]
    is_threat = bool(rows) and rows[0]["type"] in THREAT_TYPES
    return {
        "type": rows[0]["type"] if rows else None,
        "runs": len(ok),
        "errors": len(rows) - len(ok),
        "nns": _mean(r.get("nns") for r in scored) if is_threat else None,
        "collision_rate": _mean(float(bool(r.get("collided"))) for r in scored) if scored else None,
        "progress": _mean(r.get("progress") for r in scored),
        "mean_v_i": _mean(r.get("v_i") for r in ok if r.get("collided")),
        "mean_v_r": _mean(r.get("v_r") for r in ok),
        "redraws": sum(int(r.get("redraws") or 0) for r in ok),
    }


def headline(by_type: Mapping[str, Mapping[str, Any]]) -> dict[str, float | None]:
    """The headline figures (HEADLINE) from the family figures: means of family means."""
    out: dict[str, float | None] = {}
    for name, (figure, families) in HEADLINE.items():
        fams = [f for f in THREAT_TYPES if f in by_type] if families is None else families
        out[name] = _mean(by_type[f][figure] for f in fams if f in by_type)
    return out


def aggregate(rows: Iterable[Mapping[str, Any]], expected_runs: int | None = None,
              allow_incomplete: bool = False) -> dict[str, Any]:
    """Scenario, family and headline figures from run rows (dicts with at least
    scenario_id, type, status, collided, nns, progress).

    `complete`: no error rows and at least `expected_runs` rows (None: the rows given).
    An incomplete result's figures are None unless allow_incomplete, which counts error
    rows as the worst outcome (see the module docstring).
    """
    by_scenario_rows: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for r in rows:
        by_scenario_rows[r["scenario_id"]].append(r)
    all_rows = [r for rs in by_scenario_rows.values() for r in rs]
    n_err = sum(1 for r in all_rows if r.get("status") != "ok")
    complete = n_err == 0 and len(all_rows) >= (expected_runs or 0)
    scored = complete or allow_incomplete
    by_scenario = {sid: _scenario_figures(rs) for sid, rs in by_scenario_rows.items()}

    by_type: dict[str, dict[str, Any]] = {}
    families: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for fig in by_scenario.values():
        families[fig["type"]].append(fig)
    for fam, figs in families.items():
        by_type[fam] = {
            "nns": _mean(f["nns"] for f in figs) if fam in THREAT_TYPES else None,
            "collision_rate": _mean(f["collision_rate"] for f in figs),
            "progress": _mean(f["progress"] for f in figs),
            "runs": sum(f["runs"] for f in figs),
            "errors": sum(f["errors"] for f in figs),
            "scenarios": len(figs),
        }
    figures = ("nns", "collision_rate", "progress")
    if not scored:
        for fig in [*by_scenario.values(), *by_type.values()]:
            fig.update(dict.fromkeys(figures))
    return {
        **headline(by_type),
        # Progress over every family (control included): it is what NNS cannot see.
        "progress": _mean(t["progress"] for t in by_type.values()),
        "runs": len(all_rows) - n_err,
        "errors": n_err,
        "complete": complete,
        "by_type": by_type,
        "by_scenario": by_scenario,
    }
