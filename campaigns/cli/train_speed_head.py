"""`bridgead train-speed-head --data DIR [DIR ...] --checkpoint CKPT --out CKPT`.

Adds plan-refinement heads (bridgead.heads) to a trained model: the speed head and the
gate head beside it (`--target gate`, as shipped), the speed head alone (`speed`), or a
swerve head beside the checkpoint's heads (`swerve`). The model plays every scene once
with its weights frozen, the heads' inputs are cached (bridgead.training.speed_head), and
the heads are fitted on them. The input checkpoint is
never modified; rerunning after an interruption reuses the cached scenes.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, nargs="+", required=True,
                        help="dataset directories from `bridgead datagen` (several are used together)")
    parser.add_argument("--checkpoint", type=Path, required=True, help="the trained model (kept frozen)")
    parser.add_argument("--out", type=Path, required=True, help="output checkpoint: the model with the head")
    parser.add_argument("--cache", type=Path, default=None,
                        help="where the head's inputs are cached per scene (default: OUT.speed-cache)")
    parser.add_argument("--steps", type=int, default=8000)
    parser.add_argument("--batch-size", type=int, default=64, help="cached frames per step")
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--weight-decay", type=float, default=0.3,
                        help="AdamW weight decay; it pulls the head towards the mode's own timing "
                             "(docs/training.md)")
    parser.add_argument("--target", choices=("speed", "gate", "swerve"), default="gate",
                        help="gate: the speed head on the expert's distance and the gate head (which "
                             "detected agent blocks the path) on the distance capped where the chosen path "
                             "is blocked, the plan driving at the lesser (default; the shipped heads' first "
                             "fit); speed: the speed head alone; swerve: only the swerve head (which "
                             "sideways shift of the path to drive), beside the checkpoint's heads, which "
                             "are kept")
    parser.add_argument("--track-velocity", action="store_true",
                        help="the heads also read each agent's velocity from its displacement since the "
                             "last frame (docs/training.md, \"Displacement velocities\"); with --target "
                             "swerve the checkpoint's heads decide")
    parser.add_argument("--keep-margin", type=float, default=0.0,
                        help="with --target swerve: the logit margin by which a shift must beat the "
                             "mode's own path, stored with the heads as their default (a planner's "
                             "swerve_keep_margin overrides it at run time; docs/training.md)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2, help="processes playing scenes through the model")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads per process")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def main(args: argparse.Namespace) -> int:
    from bridgead.training.speed_head import SpeedHeadOptions, train_speed_head

    cache = args.cache if args.cache is not None else Path(str(args.out) + ".speed-cache")
    try:
        opts = SpeedHeadOptions(data=tuple(args.data), checkpoint=args.checkpoint, out=args.out, cache=cache,
                                steps=args.steps, batch_size=args.batch_size, lr=args.lr,
                                weight_decay=args.weight_decay, seed=args.seed, workers=args.workers,
                                threads=args.threads, target=args.target,
                                track_velocity=args.track_velocity, keep_margin=args.keep_margin).validate()
        summary = train_speed_head(opts)
    except (FileNotFoundError, ValueError, FloatingPointError) as exc:
        print(f"bridgead train-speed-head: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"heads fitted on {summary['frames']} frames (loss {summary['loss_start']:.3f} -> "
              f"{summary['loss_end']:.3f}); checkpoint {summary['out']}", file=sys.stderr)
    return 0
