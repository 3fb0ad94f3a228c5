"""`bridgead tune --controller NAME --out YAML [--trials N] [--budget-s S] [--seed K]`.

Searches the tracker's weights over the maneuver set on the physical MuJoCo car
(controllers.tuning: objective and method) and writes the tuned config with the figures
it reached. `--identify` instead runs the vehicle identification on the car
(controllers.identification) and writes the identified vehicle parameters to --out
(the shipped ones are controllers/configs/vehicle.yaml).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from controllers import TRACKER_NAMES


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controller", choices=TRACKER_NAMES, default="mpc")
    parser.add_argument("--config", default=None, help="start from this config (default: the shipped one)")
    parser.add_argument("--out", required=True, help="where to write the tuned YAML")
    parser.add_argument("--trials", type=int, default=60, help="most evaluations of the maneuver set")
    parser.add_argument("--budget-s", type=float, default=300.0, help="wall-time budget, s")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--identify", action="store_true",
                        help="identify the vehicle parameters on the car instead of tuning weights")
    parser.add_argument("--plant", choices=("mujoco", "bicycle"), default="mujoco")
    parser.add_argument("--json", action="store_true", help="print one JSON object (the figures) on stdout")


def main(args: argparse.Namespace) -> int:
    import yaml

    from campaigns.cli.track import build_plant
    from controllers.config import ConfigError, dump_config, load_config

    plant = build_plant(args.plant)
    out = Path(args.out)
    if args.identify:
        from controllers.identification import KnownData, identify_vehicle

        spec = getattr(plant, "params", None)   # the car's data sheet, where the plant has one
        known = KnownData() if spec is None else KnownData(
            mass_kg=spec.mass, yaw_inertia_kgm2=spec.yaw_inertia,
            cg_to_front_m=spec.wheelbase - spec.cog_to_rear)
        print("[tune] identifying the vehicle ...", file=sys.stderr, flush=True)
        params = identify_vehicle(plant, known, nominal_wheelbase=getattr(spec, "wheelbase", 2.7),
                                  source=f"{args.plant} car on the straight world")
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text("# Identified on the car by `bridgead tune --identify`; see provenance.\n"
                       + yaml.safe_dump(params.model_dump(mode="json"), sort_keys=False))
        if args.json:
            print(json.dumps(params.model_dump(mode="json")))
        print(f"[tune] wrote {out}", file=sys.stderr)
        return 0
    from controllers.tuning import tune

    try:
        base = load_config(args.controller, args.config)
    except ConfigError as exc:
        print(f"bridgead tune: {exc}", file=sys.stderr)
        return 2
    tuned, figures = tune(args.controller, base, plant, seed=args.seed, max_trials=args.trials,
                          budget_s=args.budget_s, log=lambda s: print(s, file=sys.stderr, flush=True))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(f"# Tuned by `bridgead tune --controller {args.controller} --trials {args.trials} "
                   f"--budget-s {args.budget_s:g} --seed {args.seed}`; figures under `tuned`.\n"
                   + dump_config(tuned))
    print(f"[tune] wrote {out}: J {figures['initial_objective_value']:.4f} -> "
          f"{figures['objective_value']:.4f}", file=sys.stderr)
    if args.json:
        print(json.dumps(figures))
    return 0
