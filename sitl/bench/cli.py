"""The ``beesight bench`` commands: benchmarks that print figures (all of them here, so a
newcomer finds them in one place). Each imports its stage lazily, so ``--help`` is instant."""

from __future__ import annotations

import argparse
from pathlib import Path

from beesight.sitl.extra import needs_sim


def _bench_vision(args: argparse.Namespace) -> int:
    from beesight.companion.config import load_config
    from beesight.sitl.bench import vision as bench_vision

    cfg = load_config(args.config)
    methods = tuple(args.methods) if args.methods else bench_vision.METHOD_NAMES
    bench_vision.run(cfg.vision, cfg.camera, frames=args.frames, methods=methods)
    return 0


def _bench_control(args: argparse.Namespace) -> int:
    from beesight.companion.config import load_config
    from beesight.sitl.bench import control as bench_control

    cfg = load_config(args.config).control
    bench_control.run(cfg, samples=args.samples)
    bench_control.run_frontal(cfg)
    return 0


def _bench_render(args: argparse.Namespace) -> int:
    from beesight.sitl.bench import render as bench_render
    from beesight.sitl.config import load_sim_config

    bench_render.run(load_sim_config(args.config), frames=args.frames)
    return 0


def _bench_sitl(args: argparse.Namespace) -> int:
    from beesight.sitl.bench import sitl as bench_sitl
    from beesight.sitl.config import load_sim_config

    bench_sitl.run(
        load_sim_config(args.config), seconds=args.seconds, against=args.against, rounds=args.rounds
    )
    return 0


def _bench_companion(args: argparse.Namespace) -> int:
    from beesight.sitl.bench import companion as bench_companion

    bench_companion.run(args.world, args.seconds)
    return 0


def _bench_flights(args: argparse.Namespace) -> int:
    import time

    from beesight.sitl.bench.flights import run_batch
    from beesight.sitl.world.files import builtin_world_names

    out = Path(args.out or f"runs/bench-flights-{time.strftime('%Y%m%d-%H%M%S')}")
    run_batch(
        args.worlds or list(builtin_world_names()),
        args.models,
        args.flows,
        args.seeds,
        out,
        args.duration,
        args.jobs,
        args.ray,
        args.config,
        autopilots=args.autopilots,
        nominal=args.nominal,
        reports=not args.no_reports,
    )
    return 0


def _bench_missions(args: argparse.Namespace) -> int:
    import time

    from beesight.companion.mission.script import example_missions
    from beesight.sitl.bench.flights import run_batch
    from beesight.sitl.flights.sim import configure

    model = args.model or configure(args.config, None, None, None, None).control.model
    out = Path(args.out or f"runs/bench-missions-{time.strftime('%Y%m%d-%H%M%S')}")
    run_batch(
        [],
        [model],
        ["lucas_kanade"],
        args.seeds,
        out,
        args.duration,
        args.jobs,
        None,
        args.config,
        autopilots=args.autopilots,
        missions=args.missions or [str(p) for p in example_missions()],
    )
    return 0


def _bench_faults(args: argparse.Namespace) -> int:
    import time

    from beesight.sitl.bench import faults as bench_faults

    out = Path(args.out or f"runs/bench-faults-{time.strftime('%Y%m%d-%H%M%S')}")
    bench_faults.run(args.worlds, args.faults, args.duration, out)
    return 0


def _bench_safety(args: argparse.Namespace) -> int:
    import time

    from beesight.sitl.bench import safety

    out = Path(args.out or f"runs/bench-safety-{time.strftime('%Y%m%d-%H%M%S')}")
    return safety.run(args.autopilots, args.faults, out)


def _bench_soak(args: argparse.Namespace) -> int:
    from beesight.sitl.bench import soak as bench_soak

    bench_soak.run(args.world, args.minutes)
    return 0


def add_bench_commands(sub: argparse._SubParsersAction) -> None:
    """``beesight bench ...`` under the top-level sub-commands ``sub``."""
    bench = sub.add_parser("bench", help="benchmarks that print figures")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    bv = bench_sub.add_parser("vision", help="per-frame vision timing and flow accuracy")
    bv.add_argument("--config", help="TOML file overriding config/default.toml")
    bv.add_argument("--frames", type=int, default=200, help="frames per measurement")
    bv.add_argument(
        "--methods", nargs="+", choices=["lucas_kanade", "horn_schunck", "farneback", "dis"]
    )
    bv.set_defaults(func=needs_sim(_bench_vision))
    bc = bench_sub.add_parser("control", help="exact vs compiled fuzzy evaluation")
    bc.add_argument("--config", help="TOML file overriding config/default.toml")
    bc.add_argument("--samples", type=int, default=1000, help="random inputs per model")
    bc.set_defaults(func=needs_sim(_bench_control))
    br = bench_sub.add_parser("render", help="virtual camera rendering per built-in world")
    br.add_argument("--config", help="TOML file overriding config/default.toml")
    br.add_argument("--frames", type=int, default=200)
    br.set_defaults(func=needs_sim(_bench_render))
    bs = bench_sub.add_parser("sitl", help="simulated seconds per wall second")
    bs.add_argument("--config", help="TOML file overriding config/default.toml")
    bs.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per case")
    bs.add_argument(
        "--against",
        metavar="REV",
        help="also fly another checkout's lockstep flight, side by side: a git revision "
        "(checked out into a temporary worktree) or a source folder",
    )
    bs.add_argument("--rounds", type=int, default=3, help="alternating rounds with --against")
    bs.set_defaults(func=needs_sim(_bench_sitl))
    bcp = bench_sub.add_parser("companion", help="frame-to-setpoint latency, multi-process")
    bcp.add_argument("--world", default="straight_corridor")
    bcp.add_argument("--seconds", type=float, default=20.0)
    bcp.set_defaults(func=needs_sim(_bench_companion))
    bf = bench_sub.add_parser("flights", help="every world x model x flow x seed, compared")
    bf.add_argument(
        "--worlds",
        nargs="+",
        default=None,
        help="built-in worlds or paths (default: every built-in world)",
    )
    bf.add_argument(
        "--models", nargs="+", default=["center_flying", "center_flying_speed", "turn_at_threshold"]
    )
    bf.add_argument(
        "--flows",
        nargs="+",
        default=["lucas_kanade"],
        choices=["lucas_kanade", "horn_schunck", "farneback", "dis"],
    )
    bf.add_argument(
        "--seeds", type=int, default=10, help="seeds 0..N-1 per combination (each draws conditions)"
    )
    bf.add_argument(
        "--nominal", action="store_true", help="fly the worlds as written: no conditions drawn"
    )
    bf.add_argument(
        "--autopilots",
        nargs="+",
        default=["ardupilot"],
        choices=["ardupilot", "px4"],
        help="simulated autopilots to compare on identical conditions",
    )
    bf.add_argument(
        "--duration",
        type=float,
        help="avoidance seconds per flight (default: the world's goal time_limit_s, else 40)",
    )
    bf.add_argument("--jobs", type=int, help="local worker processes (default: all cores)")
    bf.add_argument("--ray", help="Ray cluster address, or 'local' for a local Ray instance")
    bf.add_argument("--config", help="TOML file overriding config/default.toml")
    bf.add_argument("--out", help="output folder (default runs/bench-flights-TIMESTAMP)")
    bf.add_argument(
        "--no-reports",
        action="store_true",
        help="metrics only: no run folder and report per flight (index.html links none)",
    )
    bf.set_defaults(func=needs_sim(_bench_flights))
    bmi = bench_sub.add_parser(
        "missions", help="mission scripts over randomized seeds: legs arrived, collisions"
    )
    bmi.add_argument(
        "--missions", nargs="+", help="mission scripts (default: the example missions/*.py)"
    )
    bmi.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 per mission")
    bmi.add_argument("--autopilots", nargs="+", choices=["ardupilot", "px4"], default=["ardupilot"])
    bmi.add_argument("--model", default=None, help="fuzzy model (default: [control] model)")
    bmi.add_argument("--duration", type=float, default=300.0, help="seconds per mission at most")
    bmi.add_argument("--jobs", type=int, help="local worker processes (default: all cores)")
    bmi.add_argument("--config", help="TOML file overriding config/default.toml")
    bmi.add_argument("--out", help="output folder (default runs/bench-missions-TIMESTAMP)")
    bmi.set_defaults(func=needs_sim(_bench_missions))
    bfa = bench_sub.add_parser("faults", help="fault matrix: each fault, separate processes")
    bfa.add_argument("--worlds", nargs="+", default=["straight_corridor", "pillars"])
    bfa.add_argument("--faults", nargs="+", help="subset of fault names (default: all)")
    bfa.add_argument("--duration", type=float, default=18.0, help="avoidance seconds per cell")
    bfa.add_argument("--out", help="output folder (default runs/bench-faults-TIMESTAMP)")
    bfa.set_defaults(func=needs_sim(_bench_faults))
    bsa = bench_sub.add_parser(
        "safety", help="every way a flight ends badly, both autopilots, separate processes"
    )
    bsa.add_argument(
        "--autopilots", nargs="+", default=["ardupilot", "px4"], choices=["ardupilot", "px4"]
    )
    bsa.add_argument("--faults", nargs="+", help="fault names or name@phase (default: all)")
    bsa.add_argument("--out", help="output folder (default runs/bench-safety-TIMESTAMP)")
    bsa.set_defaults(func=needs_sim(_bench_safety))
    bso = bench_sub.add_parser("soak", help="a long lockstep flight, memory and time sampled")
    bso.add_argument(
        "--world",
        default="straight_corridor",
        help="flown there and back (default straight_corridor)",
    )
    bso.add_argument("--minutes", type=float, default=30.0, help="simulated minutes")
    bso.set_defaults(func=needs_sim(_bench_soak))
