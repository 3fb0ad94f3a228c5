"""`bridgead serve --checkpoint CKPT --port P`: the model as a NeuroNCAP-compatible HTTP node.

Serves `bridgead.adapter.BridgeADPlanner` by default; `--planner NAME` serves another
non-privileged planner of the campaign registry instead (e.g. `constant_velocity`),
which is handy to check a client against a known planner.
"""

from __future__ import annotations

import argparse
import sys

from bridgead.serve import DEFAULT_LEASE_TTL_S, DEFAULT_MAX_BODY_BYTES, NodeServer


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", default=None,
                        help="BridgeAD checkpoint (.pt); none: untrained weights")
    parser.add_argument("--port", type=int, required=True, help="TCP port (0: any free port, printed)")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default loopback)")
    parser.add_argument("--config", default="cpu", help="model configuration: cpu | paper")
    parser.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--heads", default="all",
                        help="bridgead: the plan-refinement heads that run: all (the checkpoint's), none "
                             "(the paper's model) or a comma-separated list of speed, gate, swerve")
    parser.add_argument("--planner", default="bridgead",
                        help="planner to serve (default bridgead; any non-privileged campaign planner)")
    parser.add_argument("--lease-ttl", type=float, default=DEFAULT_LEASE_TTL_S,
                        help="s without requests after which a client's lease on the node lapses")
    parser.add_argument("--max-request-mb", type=float, default=DEFAULT_MAX_BODY_BYTES / 2**20,
                        help="largest accepted request body, MiB")
    parser.add_argument("--untrained", action="store_true",
                        help="bridgead without a checkpoint: untrained weights (checks, benchmarks)")
    parser.add_argument("--verbose", action="store_true", help="log every request on stderr")


def _build_planner(args: argparse.Namespace):
    if args.planner == "bridgead":
        from bridgead.adapter import BridgeADPlanner
        from bridgead.heads.config import parse_heads_option
        return BridgeADPlanner(checkpoint=args.checkpoint, config=args.config, device=args.device,
                               num_threads=args.threads, allow_random_init=args.untrained,
                               heads=parse_heads_option(args.heads))
    if args.checkpoint is not None or args.heads != "all":
        raise ValueError(f"--checkpoint and --heads apply to the bridgead planner, not {args.planner!r}")
    from campaigns.planners import build_planner
    return build_planner({"name": args.planner})


def main(args: argparse.Namespace) -> int:
    if not 0 <= args.port <= 65535:
        print(f"bridgead serve: --port {args.port} is not a TCP port (0-65535)", file=sys.stderr)
        return 2
    if args.max_request_mb <= 0 or args.lease_ttl <= 0:
        print("bridgead serve: --max-request-mb and --lease-ttl must be positive", file=sys.stderr)
        return 2
    try:
        planner = _build_planner(args)
        server = NodeServer(planner, host=args.host, port=args.port, lease_ttl_s=args.lease_ttl,
                            max_body_bytes=int(args.max_request_mb * 2**20), verbose=args.verbose)
    except (ValueError, OSError, KeyError, RuntimeError) as exc:
        print(f"bridgead serve: {exc}", file=sys.stderr)
        return 1
    print(f"bridgead serve: {planner.name} on {server.url} (GET /alive, POST /reset, POST /infer)",
          file=sys.stderr, flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return 0
