"""summary.json, report.md and PNG plots of a result DIR, and side-by-side comparisons
(DESIGN.md, "Results").

Tables follow NeuroNCAP's closed-loop table: NNS and collision rate per family
(stationary, frontal, side) and their average (`nns`, NeuroNCAP's score), with vru, the
mean over every threat family, and progress next to them; then the driving score
(`driving_score`, NeuroNCAP's families, and over every threat family) and, per family, the
mean of each of its components (campaigns.metrics.DS_COMPONENTS).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from campaigns.metrics import DS_COMPONENTS, HEADLINE, aggregate
from campaigns.schema import SCENARIO_TYPES, THREAT_TYPES
from campaigns.store import read_meta, read_rows

PLOTS_DIR = "plots"
MAX_RUNS_PER_BEV = 10


def summarize(rows: list[dict[str, Any]], meta: dict[str, str], allow_incomplete: bool = False
              ) -> dict[str, Any]:
    """The summary.json object (scores None for an incomplete result unless allow_incomplete)."""
    expected = int(meta.get("expected_runs", len(rows)))
    agg = aggregate(rows, expected, allow_incomplete)
    return {
        "campaign": meta.get("campaign"),
        "planner": meta.get("planner"),
        "controller": meta.get("controller"),
        "safety": meta.get("safety", "none"),
        "runs": agg["runs"],
        "errors": agg["errors"],
        "expected_runs": expected,
        "complete": agg["complete"],
        "partial_figures": not agg["complete"] and allow_incomplete,
        **{name: agg[name] for name in HEADLINE},
        "progress": agg["progress"],
        "by_type": agg["by_type"],
        "by_scenario": agg["by_scenario"],
        "safety_stats": safety_totals(rows),
    }


def safety_totals(rows: list[dict[str, Any]]) -> dict[str, int] | None:
    """The safety layer's counts summed over the finished runs (None without a layer)."""
    totals: dict[str, int] = {}
    for r in rows:
        if r.get("status") == "ok" and r.get("safety_stats"):
            for k, v in json.loads(r["safety_stats"]).items():
                totals[k] = totals.get(k, 0) + int(v)
    return totals or None


def _fmt(v: Any, digits: int = 2, pct: bool = False) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return f"{100 * v:.1f}%" if pct else f"{v:.{digits}f}"


def _families(summaries: list[dict[str, Any]]) -> list[str]:
    present = {t for s in summaries for t in s["by_type"]}
    return [t for t in SCENARIO_TYPES if t in present]


def closed_loop_table(summaries: list[dict[str, Any]], labels: list[str]) -> list[str]:
    """Markdown rows: one line per result, NNS and collision rate per family, NeuroNCAP's
    average (stationary, frontal, side) and the average over every threat family."""
    fams = _families(summaries)
    threat = [f for f in fams if f in THREAT_TYPES]
    head = (["result"] + [f"NNS {f}" for f in threat] + ["NNS", "NNS all"] + [f"CR {f}" for f in threat]
            + ["CR", "CR all", "progress"] + (["progress control"] if "control" in fams else [])
            + ["DS", "DS all"] + (["DS control"] if "control" in fams else []) + ["runs", "errors"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, s in zip(labels, summaries, strict=True):
        bt = s["by_type"]
        cells = [label] + [_fmt(bt.get(f, {}).get("nns")) for f in threat]
        cells += [_fmt(s["nns"]), _fmt(s["nns_all"])]
        cells += [_fmt(bt.get(f, {}).get("collision_rate"), pct=True) for f in threat]
        cells += [_fmt(s["collision_rate"], pct=True), _fmt(s["collision_rate_all"], pct=True),
                  _fmt(s["progress"])]
        if "control" in fams:
            cells.append(_fmt(bt.get("control", {}).get("progress")))
        cells += [_fmt(s["driving_score"]), _fmt(s["driving_score_all"])]
        if "control" in fams:
            cells.append(_fmt(bt.get("control", {}).get("driving_score")))
        cells += [str(s["runs"]), str(s["errors"])]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


# Report headers of the driving score's components (campaigns.metrics.DS_COMPONENTS).
DS_HEADERS: dict[str, str] = {"ds_collision": "C", "ds_drivable_area": "DAC", "ds_driving_direction": "DDC",
                              "ds_making_progress": "MP", "ds_ego_progress": "EP", "ds_ttc": "TTC",
                              "ds_comfort": "COMFORT"}


def driving_score_table(summary: dict[str, Any]) -> list[str]:
    """Markdown rows: per family the driving score and the mean of each of its components."""
    head = ["family", "DS", *(DS_HEADERS[c] for c in DS_COMPONENTS), "runs", "errors"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for fam in _families([summary]):
        f = summary["by_type"][fam]
        cells = [fam, _fmt(f["driving_score"]), *(_fmt(f[c]) for c in DS_COMPONENTS),
                 str(f["runs"]), str(f["errors"])]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _scenario_table(summary: dict[str, Any]) -> list[str]:
    head = ["scenario", "type", "runs", "errors", "NNS", "collision rate", "progress", "DS",
            *(DS_HEADERS[c] for c in DS_COMPONENTS), "mean v_i", "mean v_r", "redraws"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for sid, f in summary["by_scenario"].items():
        cells = [sid, f["type"], str(f["runs"]), str(f["errors"]), _fmt(f["nns"]),
                 _fmt(f["collision_rate"], pct=True), _fmt(f["progress"]), _fmt(f["driving_score"]),
                 *(_fmt(f[c]) for c in DS_COMPONENTS), _fmt(f["mean_v_i"]), _fmt(f["mean_v_r"]),
                 str(f["redraws"])]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


# ---------------------------------------------------------------------- plots

def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_nns_by_family(summaries: list[dict[str, Any]], labels: list[str], path: Path) -> None:
    plt = _plt()
    fams = [f for f in _families(summaries) if f in THREAT_TYPES] + ["NeuroNCAP"]
    fig, ax = plt.subplots(figsize=(1.6 + 1.4 * len(fams), 3.2))
    width = 0.8 / max(1, len(summaries))
    for i, (label, s) in enumerate(zip(labels, summaries, strict=True)):
        vals = [s["by_type"].get(f, {}).get("nns") if f != "NeuroNCAP" else s["nns"] for f in fams]
        ax.bar(np.arange(len(fams)) + i * width, [v if v is not None else 0 for v in vals], width,
               label=label)
    ax.set_xticks(np.arange(len(fams)) + width * (len(summaries) - 1) / 2, fams)
    ax.set_ylim(0, 5)
    ax.set_ylabel("NNS (0-5)")
    ax.set_title("NeuroNCAP score by family")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_impact_speeds(rows: list[dict[str, Any]], path: Path) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.2, 4.0))
    ok = [r for r in rows if r["status"] == "ok" and r.get("v_r") is not None]
    vmax = max([r["v_r"] for r in ok] + [1.0]) * 1.05
    for fam, marker in zip(THREAT_TYPES, "osd^", strict=True):
        pts = [(r["v_r"], r["v_i"] if r["collided"] else 0.0) for r in ok if r["type"] == fam]
        if pts:
            ax.scatter(*zip(*pts, strict=True), marker=marker, s=18, label=fam, alpha=0.8)
    ax.plot([0, vmax], [0, vmax], "k--", lw=0.8, label="v_i = v_r (NNS 0)")
    ax.set_xlim(0, vmax)
    ax.set_ylim(0, vmax)
    ax.set_xlabel("reference impact speed v_r (no_action), m/s")
    ax.set_ylabel("impact speed v_i, m/s (0: no collision)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_bev(out_dir: Path, scenario_id: str, rows: list[dict[str, Any]], path: Path) -> bool:
    """Bird's-eye view of ego and target trajectories of a scenario's runs; x marks collisions."""
    from bridgead.planar import rectangle
    from campaigns.executors import trajectory_path
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 3.6))
    drawn = 0
    for r in rows[:MAX_RUNS_PER_BEV]:
        p = trajectory_path(out_dir, scenario_id, r["run_index"])
        if r["status"] != "ok" or not p.exists():
            continue
        with np.load(p) as d:
            ego = d["ego"]
            color = f"C{drawn % 10}"
            ax.plot(ego[:, 1], ego[:, 2], "-", color=color, lw=1.2)
            if "ref_ego" in d and drawn == 0:
                ax.plot(d["ref_ego"][:, 1], d["ref_ego"][:, 2], ":", color="grey", lw=1.0, label="no_action")
            if d["target"].size:
                tgt = d["target"]                          # (K, 6): t, x, y, yaw, length, width
                ax.plot(tgt[:, 1], tgt[:, 2], "--", color=color, lw=0.9, alpha=0.7)
                t_x, t_y, t_yaw, t_len, t_wid = tgt[-1, 1:6]
                box = rectangle(t_x, t_y, t_len, t_wid, t_yaw)
                ax.fill(box[:, 0], box[:, 1], color=color, alpha=0.35)
            if "ref_collision" in d:
                c = d["ref_collision"]
                ax.plot(c[0], c[1], "x", color="grey", ms=6, mew=1.5)
            if "collision" in d:
                c = d["collision"]
                ax.plot(c[0], c[1], "x", color="red", ms=9, mew=2)
        drawn += 1
    if drawn == 0:
        plt.close(fig)
        return False
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (east), m")
    ax.set_ylabel("y (north), m")
    ax.set_title(f"{scenario_id}\nego solid, target dashed (box: at the end), no_action dotted; "
                 "x: collision (grey: no_action's)", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


# ---------------------------------------------------------------------- writers

def write_report(out_dir: str | Path, allow_incomplete: bool = False) -> dict[str, Any]:
    """Write DIR/summary.json, DIR/report.md and DIR/plots/*.png; return the summary."""
    out = Path(out_dir)
    rows, meta = read_rows(out), read_meta(out)
    summary = summarize(rows, meta, allow_incomplete)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    plots = out / PLOTS_DIR
    plots.mkdir(exist_ok=True)
    plot_nns_by_family([summary], [summary["planner"] or "?"], plots / "nns_by_family.png")
    plot_impact_speeds(rows, plots / "impact_speeds.png")
    bevs = []
    for sid in summary["by_scenario"]:
        srows = [r for r in rows if r["scenario_id"] == sid]
        if plot_bev(out, sid, srows, plots / f"bev_{sid}.png"):
            bevs.append(sid)

    lines = [f"# Campaign `{summary['campaign']}`", "",
             f"planner `{summary['planner']}`, controller `{summary['controller']}`, "
             f"safety `{summary['safety']}`: {summary['runs']} runs ok, {summary['errors']} errors "
             f"of {summary['expected_runs']} expected.", ""]
    if not summary["complete"]:
        missing = max(0, summary["expected_runs"] - summary["runs"] - summary["errors"])
        lines += [f"**Incomplete result**: {summary['errors']} run(s) failed and {missing} did not run; "
                  + ("partial figures below count each failed run as a collision scoring 0."
                     if summary["partial_figures"] else
                     "no scores are given (`--allow-incomplete` shows partial figures)."), ""]
    lines += ["## Closed loop (NeuroNCAP score, collision rate)", "",
              *closed_loop_table([summary], [summary["planner"] or "?"]), "",
              "NNS = 5 without collision, else 4 max(0, 1 - v_i/v_r); mean over runs per scenario, over "
              "scenarios per family; NNS and CR average NeuroNCAP's families (stationary, frontal, side), "
              "NNS all and CR all every threat family present. Progress = distance along the route / the "
              "no_action run's distance in the same time.", "",
              "![NNS by family](plots/nns_by_family.png) ![impact speeds](plots/impact_speeds.png)", "",
              "## Driving score and its components", "", *driving_score_table(summary), "",
              "DS = C x DAC x DDC x MP x (5 EP + 5 TTC + 2 COMFORT) / 12 per run (NAVSIM's PDM score, "
              "nuPlan's closed-loop score; docs/campaigns.md \"Scores\"): C collision (0.8 max(0, 1 - "
              "v_i/v_r) in a threat run, 0 in a control run), DAC drivable area, DDC driving direction "
              "(time in an oncoming lane), MP making progress (EP >= 0.2), EP ego progress against the "
              "expert, TTC time to collision >= 0.95 s, COMFORT nuPlan's comfort bounds. Means per family; "
              "DS in the closed-loop table averages NeuroNCAP's families, DS all every threat family.", ""]
    if summary["safety_stats"]:
        st = summary["safety_stats"]
        lines += [f"Safety layer `{summary['safety']}` over all runs: "
                  + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in st.items()) + ".", ""]
    lines += ["## Scenarios", "", *_scenario_table(summary), ""]
    errors = [r for r in rows if r["status"] != "ok"]
    if errors:
        lines += ["## Errors", ""]
        for r in errors[:50]:
            first = (r.get("error") or "").strip().splitlines()[:1]
            lines.append(f"- {r['scenario_id']} run {r['run_index']}: {first[0] if first else '?'}")
        lines.append("")
    if bevs:
        lines += ["## Trajectories (bird's-eye view)", ""]
        lines += [f"![{sid}](plots/bev_{sid}.png)" for sid in bevs]
        lines.append("")
    (out / "report.md").write_text("\n".join(lines))
    return summary


def write_comparison(dirs: list[str | Path], out_file: str | Path, allow_incomplete: bool = False
                     ) -> list[dict[str, Any]]:
    """One markdown report placing several result DIRs side by side (plots next to it)."""
    summaries, labels = [], []
    for d in dirs:
        rows, meta = read_rows(d), read_meta(d)
        summaries.append(summarize(rows, meta, allow_incomplete))
        labels.append(f"{meta.get('planner', '?')} ({Path(d).name})")
    out = Path(out_file)
    out.parent.mkdir(parents=True, exist_ok=True)
    plot_path = out.with_suffix(".nns.png")
    plot_nns_by_family(summaries, labels, plot_path)
    lines = ["# Closed-loop comparison", "",
             *(f"- `{lab}`: {d}, campaign `{s['campaign']}`, controller `{s['controller']}`, safety "
               f"`{s['safety']}`{'' if s['complete'] else ' (incomplete)'}"
               for lab, d, s in zip(labels, dirs, summaries, strict=True)), "",
             *closed_loop_table(summaries, labels), "", f"![NNS by family]({plot_path.name})", "",
             "## Per scenario NNS (collision rate, progress, driving score)", ""]
    sids: list[str] = []
    for s in summaries:
        sids += [k for k in s["by_scenario"] if k not in sids]
    lines += ["| scenario | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for sid in sids:
        cells = []
        for s in summaries:
            f = s["by_scenario"].get(sid)
            cells.append("–" if f is None else
                         f"{_fmt(f['nns'])} ({_fmt(f['collision_rate'], pct=True)}, {_fmt(f['progress'])}, "
                         f"{_fmt(f['driving_score'])})")
        lines.append(f"| {sid} | " + " | ".join(cells) + " |")
    out.write_text("\n".join(lines) + "\n")
    return summaries
