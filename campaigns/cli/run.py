"""`bridgead run CAMPAIGN.yaml --out DIR ...`: run a campaign headlessly, resuming in DIR.

Exit codes: 0 all runs ok, 1 some runs failed (the result is incomplete), 2 bad input
(invalid campaign file, a DIR made by another campaign): then nothing is written.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time

EXIT_OK, EXIT_RUN_ERRORS, EXIT_BAD_INPUT = 0, 1, 2


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("campaign", help="campaign YAML file (campaigns/ncap.yaml, campaigns/smoke.yaml)")
    parser.add_argument("--out", required=True, help="result DIR (created; an existing one is resumed)")
    parser.add_argument("--planner", help="override the file's planner (expert, no_action, "
                        "constant_velocity, bridgead, http)")
    parser.add_argument("--controller", help="override the file's tracker (mpc, nmpc, pure_pursuit, stanley)")
    parser.add_argument("--runs", type=int, help="runs per scenario (overrides runs_per_scenario)")
    parser.add_argument("--safety", help="override the file's safety layer (none, rescore, tracker, "
                        "rescore_tracker)")
    parser.add_argument("--workers", type=int, default=None,
                        help="local worker processes (default: CPU count, at most the number of runs; "
                             "0 runs in this process)")
    parser.add_argument("--torch-threads", type=int, default=1, help="torch threads per worker (default 1)")
    parser.add_argument("--ray", nargs="?", const="auto", default=None, metavar="ADDRESS",
                        help="run on a Ray cluster (default address: auto / a local one)")
    parser.add_argument("--rerun", action="store_true",
                        help="write one rerun .rrd recording per run to DIR/rerun/")
    parser.add_argument("--retry-errors", action="store_true", help="run again the runs recorded as errors")
    parser.add_argument("--no-report", action="store_true", help="do not write summary.json / report.md")


def _bad(msg: str) -> int:
    print(f"bridgead run: {msg}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _hooks_factory(args: argparse.Namespace):
    """--rerun: campaigns.recording's factory (one .rrd per run under DIR/rerun/)."""
    if not args.rerun:
        return None
    try:
        from campaigns import recording
    except ImportError as exc:
        raise SystemExit(_bad(f"--rerun needs campaigns.recording, which is missing ({exc})")) from None
    out = os.path.abspath(args.out)
    if hasattr(recording, "RerunRecorderFactory"):
        return recording.RerunRecorderFactory(out)
    return functools.partial(_rerun_hooks, recording.RerunRecorder, os.path.join(out, "rerun"))


def _rerun_hooks(recorder_cls, rerun_dir: str, job):
    os.makedirs(rerun_dir, exist_ok=True)
    return recorder_cls(os.path.join(rerun_dir, f"{job.scenario_id}__{job.run_index:04d}.rrd"))


class _Progress:
    """runs done / total, ETA and the running NNS on stderr."""

    def __init__(self, total: int, already: int):
        from tqdm import tqdm
        # Redrawn often on a terminal, every 10 s into a log file.
        self.bar = tqdm(total=total, initial=already, file=sys.stderr, unit="run", dynamic_ncols=True,
                        desc="campaign", smoothing=0.1, mininterval=0.5 if sys.stderr.isatty() else 10.0)
        self.nns: list[float] = []
        self.errors = 0

    def __call__(self, row: dict) -> None:
        if row.get("status") != "ok":
            self.errors += 1
        elif row.get("nns") is not None:
            self.nns.append(float(row["nns"]))
        post = {"errors": self.errors}
        if self.nns:
            post["NNS"] = f"{sum(self.nns) / len(self.nns):.2f}"
        self.bar.set_postfix(post, refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def main(args: argparse.Namespace) -> int:
    from pathlib import Path

    from campaigns.schema import CampaignError, load_campaign
    try:
        campaign = load_campaign(args.campaign).with_overrides(args.planner, args.controller, args.runs,
                                                               args.safety)
        if args.planner is not None:
            from campaigns.schema import PlannerSpec
            PlannerSpec(name=args.planner)   # validates the name
    except CampaignError as exc:
        return _bad(str(exc))
    except ValueError as exc:
        return _bad(f"--planner: {exc}")
    if campaign.planner.name == "bridgead":
        from campaigns.planners.bridgead_planner import unavailable_reason
        why = unavailable_reason(campaign.planner.model_dump())
        if why:
            return _bad(f"planner bridgead: {why}")
    if args.workers is not None and args.workers < 0:
        return _bad(f"--workers must be >= 0 (got {args.workers})")
    if args.torch_threads < 1:
        return _bad(f"--torch-threads must be >= 1 (got {args.torch_threads})")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return _bad(f"--out {out} exists and is not a directory")

    from campaigns.jobs import plan_jobs
    from campaigns.runner import RunOptions
    from campaigns.store import ResultsStore, StoreMismatch

    jobs = plan_jobs(campaign)
    identity = {"campaign_sha256": campaign.source_sha256, "campaign": campaign.name,
                "planner": campaign.planner.name, "controller": campaign.controller.name,
                "safety": campaign.safety.name}
    # Check a resumed DIR before creating anything in it.
    if (out / "results.sqlite").exists():
        from campaigns.store import read_meta
        existing = read_meta(out)
        diffs = [f"{k}: DIR has {existing[k]!r}, this run has {v!r}"
                 for k, v in identity.items() if k in existing and existing[k] != v]
        if diffs:
            return _bad(f"{out} holds results of a different campaign; refusing to resume into it "
                        f"({'; '.join(diffs)}). Use another --out DIR.")
    try:
        hooks_factory = _hooks_factory(args)
    except SystemExit as exc:
        return int(exc.code)
    run_ray = None
    ray_unavailable: type[Exception] = RuntimeError
    if args.ray is not None:
        try:
            from campaigns.ray_executor import RayUnavailable as ray_unavailable
            from campaigns.ray_executor import run_ray
        except ImportError as exc:
            return _bad(f"--ray needs campaigns.ray_executor.run_ray, which is missing ({exc})")
        from campaigns.ray_executor import check_address
        try:
            # An unreachable cluster is bad input: found before DIR gets a results.sqlite.
            check_address(args.ray)
        except ray_unavailable as exc:
            return _bad(f"--ray: {exc}")

    store = ResultsStore(out)
    try:
        store.bind(identity)
    except StoreMismatch as exc:
        return _bad(str(exc))
    with store:
        # --runs may grow a resumed campaign: the summary's "complete" counts the largest plan.
        expected = max(len(jobs), int(store.meta().get("expected_runs", 0)))
        store.set_meta("expected_runs", str(expected))
        pending = store.pending(jobs, retry_errors=args.retry_errors)
        options = RunOptions(hooks_factory=hooks_factory, torch_threads=args.torch_threads)
        workers = args.workers if args.workers is not None else min(os.cpu_count() or 1, max(1, len(pending)))
        print(f"[campaign] {campaign.name}: {len(jobs)} runs, {len(jobs) - len(pending)} already done, "
              f"{len(pending)} to run on {'ray' if run_ray else f'{workers} worker(s)'}; planner "
              f"{campaign.planner.name}, controller {campaign.controller.name} -> {out}",
              file=sys.stderr, flush=True)
        start = time.perf_counter()
        progress = _Progress(len(jobs), len(jobs) - len(pending))
        try:
            if run_ray is not None:
                run_ray(pending, campaign, options, store, None if args.ray == "auto" else args.ray,
                        on_row=progress)
            else:
                from campaigns.executors import run_local
                run_local(pending, campaign, options, store, workers=workers, on_row=progress)
        except ray_unavailable as exc:
            if run_ray is None:
                raise
            progress.close()
            return _bad(f"--ray: {exc}")
        finally:
            progress.close()
        print(f"[campaign] {len(pending)} runs in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    if args.no_report:
        from campaigns.metrics import aggregate
        from campaigns.store import read_rows
        agg = aggregate(read_rows(out))
        errors, complete = agg["errors"], agg["errors"] == 0
    else:
        from campaigns.report import write_report
        summary = write_report(out)
        errors, complete = summary["errors"], summary["complete"]
        print(f"[campaign] NNS {summary['nns']}, collision rate {summary['collision_rate']}, progress "
              f"{summary['progress']}; report: {out / 'report.md'}", file=sys.stderr)
    if errors or not complete:
        print(f"[campaign] INCOMPLETE: {errors} run(s) failed; see {out / 'report.md'} "
              f"(re-run with --retry-errors)", file=sys.stderr)
        return EXIT_RUN_ERRORS
    return EXIT_OK
