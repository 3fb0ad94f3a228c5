"""NeuroNCAP score and its aggregation (DESIGN.md, "Scoring"; NeuroNCAP, Ljungbergh et al.
2024, and its code atonderski/neuro-ncap).

NNS of a run = 5 without collision, else 4 * max(0, 1 - v_i / v_r), with v_i the impact
speed (norm of the relative velocity at first contact) and v_r the reference impact
speed of the `no_action` run of the same draw. Aggregation as NeuroNCAP: mean over runs
per scenario, mean over scenarios per family, and `nns` = the mean of the stationary,
frontal and side family means (NeuroNCAP's three families). Beside it: `nns_vru` (the
testbed's pedestrian and cyclist family) and `nns_all` (the mean over every threat family
present). Collision rate aggregates the same way (`collision_rate`, `_vru`, `_all`).

The driving score (`driving_score`, docs/campaigns.md "Scores"), in [0, 1] per run, after
NAVSIM's PDM score (Dauner et al. 2024) and nuPlan's closed-loop score (Caesar et al.;
nuplan-devkit's metrics): multipliers C (collision, NeuroNCAP's impact-speed factor), DAC
(drivable area), DDC (driving direction), MP (making progress) times the weighted mean
(5 EP + 5 TTC + 2 COMFORT) / 12 of ego progress, time-to-collision within bound and comfort.
It is aggregated like `nns` (`driving_score`, `_vru`, `_all`; by_type includes control).

Errors: a campaign with error rows (or runs not yet run) is incomplete, and its scores
are None unless partial figures are asked for (`allow_incomplete`). Partial figures
count an error row as the worst outcome of its family (a collision scoring NNS 0, no
progress, driving score 0), so that an error never improves a score.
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
    "driving_score": ("driving_score", NEURONCAP_TYPES),
    "driving_score_vru": ("driving_score", ("vru",)),
    "driving_score_all": ("driving_score", None),
}

# ---------------------------------------------------------------------- driving score
# The driving score's components, as row columns (campaigns.store) and report columns,
# in the order of the formula. Each is in [0, 1].
DS_COMPONENTS: tuple[str, ...] = ("ds_collision", "ds_drivable_area", "ds_driving_direction",
                                  "ds_making_progress", "ds_ego_progress", "ds_ttc", "ds_comfort")
# NAVSIM PDM score weights of the weighted mean (nuPlan: progress 5, TTC 5, comfort 2; its
# speed-limit term (4) has no counterpart here: the worlds have no speed limits).
DS_WEIGHTS: dict[str, float] = {"ds_ego_progress": 5.0, "ds_ttc": 5.0, "ds_comfort": 2.0}
# NeuroNCAP's NNS for a collision is 4 (1 - v_i/v_r) of 5: the driving score's collision
# multiplier is that factor scaled to [0, 1] (= NNS / 5).
COLLISION_FACTOR = 0.8
# nuPlan's ego_is_making_progress: progress below this fraction of the expert's scores 0.
MIN_PROGRESS = 0.2
# NAVSIM: when the reference drives less than this (m), ego progress counts as 1.
MIN_REFERENCE_DISTANCE_M = 5.0
# Driving direction: nuPlan scores 1 / 0.5 / 0 for up to 2 m / up to 6 m / more driven
# against the traffic direction within 1 s. Here the measure is the time the ego's centre
# spends beyond the centre line (in an oncoming lane); the two thresholds are ours
# (docs/campaigns.md "Scores").
ONCOMING_TOLERANCE_S = 0.5
ONCOMING_VIOLATION_S = 2.0
# Time to collision: nuPlan's time_to_collision_within_bound fails below 0.95 s (NAVSIM 0.9 s).
TTC_THRESHOLD_S = 0.95
# nuPlan's ego_is_comfortable bounds (nuplan-devkit's simulation metric config), on the
# run's Savitzky-Golay filtered 10 Hz signals (campaigns.runner): row column -> bound.
COMFORT_MIN: dict[str, float] = {"comfort_min_lon_accel_mps2": -4.05}
COMFORT_MAX: dict[str, float] = {
    "comfort_max_lon_accel_mps2": 2.40,
    "comfort_max_abs_lat_accel_mps2": 4.89,
    "comfort_max_abs_jerk_mps3": 8.37,
    "comfort_max_abs_lon_jerk_mps3": 4.13,
    "comfort_max_abs_yaw_rate_radps": 0.95,
    "comfort_max_abs_yaw_accel_radps2": 1.93,
}
COMFORT_COLUMNS: tuple[str, ...] = (*COMFORT_MIN, *COMFORT_MAX)


def collision_multiplier(threat: bool, collided: bool, v_i: float | None, v_r: float | None) -> float:
    """C: 1 without collision; a threat run's collision NeuroNCAP's impact-speed factor
    0.8 max(0, 1 - v_i/v_r) (= NNS/5); a control run's collision (no reference) 0."""
    if not collided:
        return 1.0
    if not threat:
        return 0.0
    return COLLISION_FACTOR * nns(True, v_i, v_r) / 4.0   # nns: 4 (1 - v_i/v_r), checked


def drivable_area_compliance(offroad: bool) -> float:
    """DAC: 0 once the ego footprint left the drivable area, else 1 (nuPlan, NAVSIM)."""
    return 0.0 if offroad else 1.0


def driving_direction_compliance(oncoming_time_s: float) -> float:
    """DDC: nuPlan's three levels (1, 0.5, 0) with the time spent in an oncoming lane."""
    if not oncoming_time_s >= 0:
        raise ValueError(f"oncoming_time_s must be >= 0, got {oncoming_time_s}")
    if oncoming_time_s <= ONCOMING_TOLERANCE_S:
        return 1.0
    return 0.5 if oncoming_time_s <= ONCOMING_VIOLATION_S else 0.0


def progress_reference_m(row: Mapping[str, Any]) -> float | None:
    """The distance ego progress is relative to: the expert reference rollout's
    (`expert_distance_m`, by the end time of the planner's run)."""
    return row.get("expert_distance_m")


def ego_progress(distance_m: float, reference_m: float) -> float:
    """EP: the distance driven over the reference's, clipped to [0, 1]; 1 when the reference
    drove less than 5 m (NAVSIM's rule: too little to compare)."""
    if reference_m < MIN_REFERENCE_DISTANCE_M:
        return 1.0
    return min(1.0, max(0.0, distance_m / reference_m))


def making_progress(ep: float) -> float:
    """MP: 0 when ego progress is below 0.2 (nuPlan's ego_is_making_progress), else 1."""
    return 0.0 if ep < MIN_PROGRESS else 1.0


def ttc_within_bound(min_ttc_s: float | None) -> float:
    """TTC: 0 when the projected time to collision fell below the threshold, else 1
    (min_ttc_s None: no projected collision within it)."""
    return 0.0 if min_ttc_s is not None and min_ttc_s < TTC_THRESHOLD_S else 1.0


def comfort(extremes: Mapping[str, Any]) -> float:
    """COMFORT: 1 when every COMFORT_COLUMNS extreme stays within nuPlan's bounds, else 0."""
    missing = [k for k in COMFORT_COLUMNS if extremes.get(k) is None]
    if missing:
        raise KeyError(f"comfort needs {missing}")
    ok = (all(extremes[k] >= lo for k, lo in COMFORT_MIN.items())
          and all(extremes[k] <= hi for k, hi in COMFORT_MAX.items()))
    return 1.0 if ok else 0.0


def driving_score(parts: Mapping[str, float]) -> float:
    """C x DAC x DDC x MP x (5 EP + 5 TTC + 2 COMFORT) / 12 from the DS_COMPONENTS values."""
    missing = [k for k in DS_COMPONENTS if parts.get(k) is None]
    if missing:
        raise KeyError(f"driving score needs {missing}")
    multiplier = (parts["ds_collision"] * parts["ds_drivable_area"] * parts["ds_driving_direction"]
                  * parts["ds_making_progress"])
    weighted = sum(w * parts[k] for k, w in DS_WEIGHTS.items()) / sum(DS_WEIGHTS.values())
    return float(multiplier * weighted)


def driving_score_columns(row: Mapping[str, Any]) -> dict[str, float]:
    """The DS_COMPONENTS and `driving_score` of a finished run's row (needs type, collided,
    v_i, v_r, offroad, oncoming_time_s, min_ttc_s, COMFORT_COLUMNS, distance_m and a
    progress reference)."""
    ep = ego_progress(float(row["distance_m"]), float(progress_reference_m(row)))
    parts = {
        "ds_collision": collision_multiplier(row["type"] in THREAT_TYPES, bool(row["collided"]),
                                             row.get("v_i"), row.get("v_r")),
        "ds_drivable_area": drivable_area_compliance(bool(row["offroad"])),
        "ds_driving_direction": driving_direction_compliance(float(row["oncoming_time_s"])),
        "ds_making_progress": making_progress(ep),
        "ds_ego_progress": ep,
        "ds_ttc": ttc_within_bound(row.get("min_ttc_s")),
        "ds_comfort": comfort(row),
    }
    return {**parts, "driving_score": driving_score(parts)}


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
    return {**row, "collided": threat, "nns": 0.0 if threat else None, "progress": 0.0, "v_i": None,
            "driving_score": 0.0, **dict.fromkeys(DS_COMPONENTS, 0.0)}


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
        "driving_score": _mean(r.get("driving_score") for r in scored),
        **{c: _mean(r.get(c) for r in scored) for c in DS_COMPONENTS},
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
    scenario_id, type, status, collided, nns, progress; driving_score and DS_COMPONENTS
    where present: rows written before the driving score give None figures).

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
            "driving_score": _mean(f["driving_score"] for f in figs),
            **{c: _mean(f[c] for f in figs) for c in DS_COMPONENTS},
            "runs": sum(f["runs"] for f in figs),
            "errors": sum(f["errors"] for f in figs),
            "scenarios": len(figs),
        }
    figures = ("nns", "collision_rate", "progress", "driving_score", *DS_COMPONENTS)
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
