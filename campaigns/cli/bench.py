"""`bridgead bench [--json] [--only SECTION] [--quick]`: performance figures of every part.

Each part owns a section: a function `section(quick=...) -> dict` in its package's
`bench` module (the controllers' one is handed the physical car from here). Figures are
medians of many runs; ratios are measured side by side in the same invocation.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import traceback
from collections.abc import Callable


def _worlds(quick: bool) -> dict:
    from worlds.bench import section
    return section(quick=quick)


def _controllers(quick: bool) -> dict:
    # controllers never import worlds: the physical car is handed in here, at the top of the stack
    from controllers.bench import section
    from worlds.plant import MujocoCarPlant
    return section(lambda: MujocoCarPlant("straight"), quick=quick)


def _model(quick: bool) -> dict:
    from bridgead.model_bench import section
    return section(quick=quick)


def _campaigns(quick: bool) -> dict:
    from campaigns.bench import section
    return section(quick=quick)


def _recording(quick: bool) -> dict:
    from campaigns.recording import bench_section
    return bench_section(quick=quick)


SECTIONS: dict[str, Callable[[bool], dict]] = {
    "worlds": _worlds,
    "controllers": _controllers,
    "model": _model,
    "campaigns": _campaigns,
    "recording": _recording,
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
            figures = SECTIONS[name](args.quick)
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
