"""`bridgead eval-openloop --data DIR --checkpoint CKPT --json`: open-loop metrics.

Planning L2 and collision rate at 1/2/3 s, detection mAP/NDS, tracking AMOTA/AMOTP/IDS,
motion minADE/minFDE/MR/EPA and map AP per class on a generated (held-out) split.
Definitions: docs/training.md.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, nargs="+", required=True,
                        help="held-out dataset directory (several are evaluated as one split)")
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="checkpoint (default: the shipped bridgead/checkpoints/bridgead_cpu.pt)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--max-scenes", type=int, default=None)
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument("--swerve-keep-margin", type=float, default=None,
                        help="the swerve head's keep margin in place of the checkpoint's (docs/training.md)")
    parser.add_argument("--heads", default="all",
                        help="the plan-refinement heads that run: all (the checkpoint's), none (the "
                             "paper's model) or a comma-separated list of speed, gate, swerve")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _clean(value):
    """NaN -> None so that the JSON is standard."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return value


def main(args: argparse.Namespace) -> int:
    import torch

    from bridgead.evaluation.openloop import evaluate

    if args.threads:
        torch.set_num_threads(args.threads)
    checkpoint = args.checkpoint
    if checkpoint is None:
        from bridgead.adapter import DEFAULT_CHECKPOINT
        checkpoint = DEFAULT_CHECKPOINT
    try:
        from bridgead.heads.config import parse_heads_option

        data = args.data[0] if len(args.data) == 1 else tuple(args.data)
        result = evaluate(checkpoint, data, device=args.device, max_scenes=args.max_scenes,
                          swerve_keep_margin=args.swerve_keep_margin, heads=parse_heads_option(args.heads))
    except (FileNotFoundError, ValueError) as exc:
        print(f"bridgead eval-openloop: {exc}", file=sys.stderr)
        return 2
    result = _clean(result)
    from campaigns.cli.main import print_result
    print_result(result, args.json)
    return 0
