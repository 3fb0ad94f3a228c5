"""`bridgead vehicle-check [--json] [--quick]`: physical checks of the ego car.

Full braking from 20 m/s, straight running at 15 m/s with zero steering, steady-state
cornering at several speeds against the kinematic bicycle, reachable top speed.
"""

from __future__ import annotations

import argparse
import json
import sys


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout, nothing else")
    parser.add_argument("--quick", action="store_true", help="fewer cornering speeds, shorter top-speed run")


def main(args: argparse.Namespace) -> int:
    from worlds.vehicle_checks import run_all

    print("[vehicle-check] braking, straight line, cornering, top speed ...", file=sys.stderr, flush=True)
    result = run_all(quick=args.quick)
    if args.json:
        print(json.dumps(result))
        return 0
    for key, value in result.items():
        if key == "cornering":
            print("cornering:")
            for row in value:
                print("  " + ", ".join(f"{k}={v:.4g}" for k, v in row.items()))
        else:
            print(f"{key}: {value}")
    return 0
