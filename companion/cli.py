"""The ``beesight`` command. Subcommands import their stage lazily, so ``--help`` is instant."""

from __future__ import annotations

import argparse
import sys

from vision.errors import BeesightError


def _bench_vision(args: argparse.Namespace) -> int:
    from companion.config import load_config
    from sitl import bench_vision

    cfg = load_config(args.config)
    methods = tuple(args.methods) if args.methods else bench_vision.METHOD_NAMES
    bench_vision.run(cfg.vision, cfg.camera, frames=args.frames, methods=methods)
    return 0


def _bench_control(args: argparse.Namespace) -> int:
    from companion.config import load_config
    from sitl import bench_control

    bench_control.run(load_config(args.config).control, samples=args.samples)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="beesight",
        description="Bee-inspired optical-flow obstacle avoidance for quadcopters.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    bench = sub.add_parser("bench", help="benchmarks that print figures")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    bv = bench_sub.add_parser("vision", help="per-frame vision timing and flow accuracy")
    bv.add_argument("--config", help="TOML file overriding config/default.toml")
    bv.add_argument("--frames", type=int, default=200, help="frames per measurement")
    bv.add_argument(
        "--methods", nargs="+", choices=["lucas_kanade", "horn_schunck", "farneback", "dis"]
    )
    bv.set_defaults(func=_bench_vision)
    bc = bench_sub.add_parser("control", help="exact vs compiled fuzzy evaluation")
    bc.add_argument("--config", help="TOML file overriding config/default.toml")
    bc.add_argument("--samples", type=int, default=1000, help="random inputs per model")
    bc.set_defaults(func=_bench_control)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except BeesightError as exc:
        print(f"beesight: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
