"""`bridgead report DIR [DIR ...] --out FILE`: one report placing several result DIRs side by side."""

from __future__ import annotations

import argparse
import sys


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dirs", nargs="+", help="result DIRs written by `bridgead run`")
    parser.add_argument("--out", required=True, help="markdown FILE to write (a PNG is written next to it)")
    parser.add_argument("--allow-incomplete", action="store_true",
                        help="partial figures for results with failed runs (each counts as a collision "
                             "scoring 0); without it such a result's scores are null")


def main(args: argparse.Namespace) -> int:
    from campaigns.report import write_comparison
    try:
        summaries = write_comparison(args.dirs, args.out, args.allow_incomplete)
    except FileNotFoundError as exc:
        print(f"bridgead report: {exc}", file=sys.stderr)
        return 2
    for d, s in zip(args.dirs, summaries, strict=True):
        print(f"{d}: planner {s['planner']}, NNS {s['nns']} (vru {s['nns_vru']}, all {s['nns_all']}), "
              f"collision rate {s['collision_rate']}, "
              f"progress {s['progress']}", file=sys.stderr)
    print(f"report: {args.out}", file=sys.stderr)
    return 0
