"""`bridgead run CAMPAIGN.yaml --out DIR ...`: run a campaign headlessly, resuming in DIR.

Exit codes: 0 all runs ok, 1 some runs failed (the result is incomplete), 2 bad input
(invalid campaign file, a DIR made by another campaign): then nothing is written.
"""

from __future__ import annotations

import argparse
import sys

from campaigns.campaign_run import EXIT_BAD_INPUT, EXIT_OK, EXIT_RUN_ERRORS

__all__ = ["EXIT_BAD_INPUT", "EXIT_OK", "EXIT_RUN_ERRORS", "configure", "main"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("campaign", help="campaign YAML file (campaigns/ncap.yaml, campaigns/smoke.yaml)")
    parser.add_argument("--out", required=True, help="result DIR (created; an existing one is resumed)")
    parser.add_argument("--planner", help="override the file's planner (expert, no_action, "
                        "constant_velocity, stop, bridgead, http; python, your own class, is chosen "
                        "in the file: it needs a target)")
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
    parser.add_argument("--allow-incomplete", action="store_true",
                        help="give partial figures for a result with failed runs (each counts as a "
                             "collision scoring 0); without it such a result's scores are null")
    cache = parser.add_mutually_exclusive_group()
    cache.add_argument("--reference-cache", metavar="DIR", default=None,
                       help="cache of the no_action and expert reference rollouts, shared by every "
                            "planner and campaign (default: $BRIDGEAD_REFERENCE_CACHE, else "
                            "~/.cache/bridgead/references)")
    cache.add_argument("--no-reference-cache", action="store_true",
                       help="simulate every reference rollout afresh and store none")


def main(args: argparse.Namespace) -> int:
    from campaigns.campaign_run import BadInput, RunRequest, run_campaign

    request = RunRequest(campaign=args.campaign, out=args.out, planner=args.planner,
                         controller=args.controller, runs=args.runs, safety=args.safety,
                         workers=args.workers, torch_threads=args.torch_threads, ray=args.ray,
                         rerun=args.rerun, retry_errors=args.retry_errors, no_report=args.no_report,
                         allow_incomplete=args.allow_incomplete, reference_cache=args.reference_cache,
                         no_reference_cache=args.no_reference_cache)
    try:
        return run_campaign(request)
    except BadInput as exc:
        print(f"bridgead run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
