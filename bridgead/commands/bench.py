"""`bridgead bench [--json] [--only SECTION] [--quick]`: performance figures of every part.

Each part owns a section: a function `section(quick: bool) -> dict` in its package's
`bench` module. Figures are medians of many runs; ratios are measured side by side in
the same invocation.
"""

from __future__ import annotations

import argparse
import importlib
import json
import platform
import sys
import time
import traceback

SECTIONS: dict[str, str] = {
    "worlds": "worlds.bench",
    "controllers": "controllers.bench",
    "model": "bridgead.model_bench",
    "campaigns": "campaigns.bench",
}


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout, nothing else")
    parser.add_argument("--only", choices=sorted(SECTIONS), action="append",
                        help="run only this section (repeatable)")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (noisier figures)")


def main(args: argparse.Namespace) -> int:
    names = args.only or list(SECTIONS)
    result: dict[str, object] = {
        "machine": {"platform": platform.platform(), "python": platform.python_version()},
        "sections": {},
    }
    failed = False
    for name in names:
        print(f"[bench] {name} ...", file=sys.stderr, flush=True)
        start = time.perf_counter()
        try:
            figures = importlib.import_module(SECTIONS[name]).section(quick=args.quick)
        except Exception as exc:  # one part failing must not hide the others' figures
            failed = True
            traceback.print_exc(file=sys.stderr)
            figures = {"error": f"{type(exc).__name__}: {exc}"}
        result["sections"][name] = figures
        # DESIGN.md's names (render_ms_per_frame_set, mpc_step_ms_p50, ...) are top-level keys too.
        for key, value in figures.items():
            if key != "error" and not isinstance(value, dict):
                result.setdefault(key, value)
        print(f"[bench] {name} done in {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
    if args.json:
        print(json.dumps(result))
    else:
        for name, figures in result["sections"].items():
            print(f"== {name}")
            for key, value in figures.items():
                print(f"  {key}: {value}")
    return 1 if failed else 0
