"""The ``beesight`` command: the board's own sub-commands (``fly``, ``replay``, ``config``), and
those other installed parts add through the ``beesight.commands`` entry point (the SITL's
``sim``, ``sitl``, ``world``, ``bench``). Sub-commands import their stage lazily, so ``--help``
is instant."""

from __future__ import annotations

import argparse
import sys
import time
from importlib.metadata import entry_points
from pathlib import Path

from beesight.config.errors import BeesightError

STARTED_S = time.monotonic()  # when the command began (after the interpreter's start)


def _fly(args: argparse.Namespace) -> int:
    import logging

    from beesight.companion.mission.api import Mission
    from beesight.companion.mission.script import flight

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    live = None
    if args.live is not None:
        from beesight.companion.telemetry.sinks import parse_live

        live = parse_live(args.live or None)
    mission = Mission(
        args.connect,
        args.camera,
        args.config,
        log_dir=Path(args.log_dir) if args.log_dir else None,
        live=live,
    )
    if live is not None:
        port = mission.telemetry.live_port
        print(f"beesight fly: live view on ws://{live[0]}:{port} (Foxglove)", flush=True)
    mission.guard.on_phase = lambda phase: print(f"beesight fly: phase {phase.value}", flush=True)
    mission.guard.on_phase(mission.guard.phase)
    if args.fault_hooks:
        _install_fault_hooks()
    try:
        with flight(mission, lambda text: print(f"beesight fly: {text}", flush=True)) as end:
            print(
                f"beesight fly: autopilot {mission.state.kind.value} in {mission.state.mode}; "
                f"logs in {mission.log_dir}",
                flush=True,
            )
            mission.preflight(strict=args.strict)
            if args.takeoff is not None:
                mission.engage(args.takeoff, args.ready_timeout)
            reason = mission.avoid(
                seconds=args.duration, record=Path(args.record) if args.record else None
            )
            _print_figures(mission, reason.value)
            if args.land and mission.guard.ours() and mission.guard.stop_reason is None:
                mission.land()
            end.why = reason.value
    finally:  # every end of the flight, an error's too
        _write_report(mission.log_dir)
    return 0


def _write_report(run_dir: Path | None) -> None:
    """The run's report.html; a report that cannot be written never fails the flight."""
    if run_dir is None:
        return
    from beesight.companion.report import write_report

    try:
        print(f"beesight fly: report {write_report(run_dir)}", flush=True)
    except Exception as exc:  # the flight is over and its logs are safe: say why, go on
        print(f"beesight fly: no report ({type(exc).__name__}: {exc})", flush=True)


def _report(args: argparse.Namespace) -> int:
    from beesight.companion.report import write_report

    print(f"beesight report: {write_report(Path(args.run_dir))}")
    return 0


def _install_fault_hooks() -> None:
    """``beesight bench safety``'s faults from outside, into the running loop: SIGUSR1 raises
    an exception wherever the main thread is, SIGUSR2 stalls it for 1 s."""
    import signal

    def exception(_signum, _frame):
        raise RuntimeError("injected fault (SIGUSR1)")

    def stall(_signum, _frame):
        time.sleep(1.0)

    signal.signal(signal.SIGUSR1, exception)
    signal.signal(signal.SIGUSR2, stall)


def _print_figures(mission, reason: str) -> None:
    figures = mission.last_summary.as_dict() if mission.last_summary else {}
    figures.pop("link", None)
    line = ", ".join(
        f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in figures.items()
    )
    print(f"beesight fly: ended ({reason}); {line}", flush=True)
    steps = ", ".join(f"{name} {seconds:.3f} s" for name, seconds in mission.startup)
    first = mission.first_setpoint_s
    since = f"; first setpoint {first - STARTED_S:.3f} s after start" if first else ""
    print(f"beesight fly: start-up: {steps}{since}", flush=True)


def _replay(args: argparse.Namespace) -> int:
    from beesight.companion.config import load_config
    from beesight.companion.replay import replay

    rows = replay(args.video, load_config(args.config), Path(args.out) if args.out else None)
    print(f"beesight replay: {len(rows)} frames" + (f" -> {args.out}" if args.out else ""))
    return 0


def _config_show(args: argparse.Namespace) -> int:
    from beesight.companion.config import effective_toml

    sys.stdout.write(effective_toml(args.config))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="beesight",
        description="Bee-inspired optical-flow obstacle avoidance for quadcopters.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    fl = sub.add_parser("fly", help="the companion process: avoid obstacles with a camera")
    fl.add_argument(
        "--connect",
        required=True,
        help="MAVLink URL: udpout:127.0.0.1:14550, tcp:127.0.0.1:5760, /dev/ttyAMA0,921600, ...",
    )
    fl.add_argument(
        "--camera",
        required=True,
        help="/dev/video0, 0, file:flight.mp4, rtsp://..., or the SITL camera "
        "http://127.0.0.1:8080/stream.mjpg",
    )
    fl.add_argument("--config", help="TOML file overriding config/default.toml")
    fl.add_argument("--duration", type=float, help="seconds of avoidance, then exit")
    fl.add_argument(
        "--takeoff",
        type=float,
        metavar="HEIGHT_M",
        help="first set GUIDED/OFFBOARD, arm and take off (SITL and tests)",
    )
    fl.add_argument(
        "--land",
        action="store_true",
        help="land at the end (only if the vehicle is still ours: never after a takeover)",
    )
    fl.add_argument(
        "--strict",
        action="store_true",
        help="refuse to fly when the autopilot's own setpoint timeout (GUID_TIMEOUT,"
        " COM_OF_LOSS_T / COM_OBL_RC_ACT) allows longer uncommanded flight than"
        " [companion.failsafe] max_uncommanded_s",
    )
    fl.add_argument(
        "--ready-timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="with --takeoff: how long to wait for the autopilot's position estimate (default"
        " 60; a real ArduCopter SITL needs about 45 s after boot)",
    )
    fl.add_argument("--log-dir", help="folder for this flight's logs")
    fl.add_argument("--fault-hooks", action="store_true", help=argparse.SUPPRESS)
    fl.add_argument("--record", help="save the camera's frames as a video (.avi) for replay")
    fl.add_argument(
        "--live",
        nargs="?",
        const="",
        metavar="[HOST:]PORT",
        help="serve the telemetry live to Foxglove over its WebSocket protocol (default"
        " 127.0.0.1:8765; the camera throttled to a third of the frames, half size)",
    )
    fl.set_defaults(func=_fly)

    rep = sub.add_parser("report", help="a run folder's report.html (sim and fly write it)")
    rep.add_argument("run_dir", help="the run folder (beesight fly --log-dir, beesight sim --out)")
    rep.set_defaults(func=_report)

    rp = sub.add_parser("replay", help="a recorded video through vision and control, as CSV")
    rp.add_argument("video", help="video file (e.g. recorded with beesight fly --record)")
    rp.add_argument("--out", help="CSV of the L/M/R series and commands")
    rp.add_argument("--config", help="TOML file overriding config/default.toml")
    rp.set_defaults(func=_replay)

    cf = sub.add_parser("config", help="the configuration a flight will use")
    cf_sub = cf.add_subparsers(dest="config_command", required=True)
    cs = cf_sub.add_parser("show", help="the effective configuration (defaults + FILE) as TOML")
    cs.add_argument("--config", help="TOML file overriding the built-in defaults")
    cs.set_defaults(func=_config_show)
    for ep in entry_points(group="beesight.commands"):
        ep.load()(sub)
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
