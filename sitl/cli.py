"""The SITL's commands (``beesight sim``, ``sitl``, ``world``, ``bench``), added to the
``beesight`` command through the ``beesight.commands`` entry point: the companion's CLI finds
them at run time and never imports the SITL. Each imports its stage lazily, and says which
extra to install when the SITL's dependencies are missing."""

from __future__ import annotations

import argparse
import signal
import threading
from pathlib import Path

from beesight.config.errors import ConfigError
from beesight.sitl.bench.cli import add_bench_commands
from beesight.sitl.extra import needs_sim


def _world_preview(args: argparse.Namespace) -> int:
    from pathlib import Path

    from beesight.sitl.config import load_sim_config
    from beesight.sitl.render.preview import preview

    view, top = preview(args.name, load_sim_config(args.config), Path(args.out), args.time)
    print(f"start view: {view}\nmap:        {top}")
    return 0


def _world_list(args: argparse.Namespace) -> int:
    from beesight.sitl.world.files import builtin_world_names, load_world

    for name in builtin_world_names():
        print(f"{name:<24} {load_world(name).description}")
    return 0


def _stop_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM: a long-running command ends cleanly on either."""
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    return stop


def _sitl_firmware(args: argparse.Namespace, cfg, world, out: Path) -> int:
    """``beesight sitl --backend ardupilot-json | px4-hil``: the whole harness (world,
    camera, collisions, goal, journal) as the physics of a real ArduCopter or PX4 SITL."""
    from beesight.sitl.firmware.harness import FirmwareHarness

    out.mkdir(parents=True, exist_ok=True)
    camera_port = None if args.camera_port < 0 else args.camera_port
    interface = "px4" if args.backend == "px4-hil" else "ardupilot-json"
    port = args.json_port if interface == "ardupilot-json" else args.hil_port
    harness = FirmwareHarness(
        world, cfg, out, json_port=port, camera_port=camera_port, interface=interface
    )
    stop = _stop_on_signals()
    harness.journal.event("start", 0.0, world=world.name, autopilot=args.backend)
    if interface == "px4":
        how = (
            f"simulator for PX4 SITL on tcp 127.0.0.1:{harness.server.port} (PX4 connects:"
            f" PX4_SYS_AUTOSTART=10016 px4 ...); home {harness.home}"
        )
    else:
        how = (
            f"JSON physics for ArduPilot SITL on udp 127.0.0.1:{harness.server.port}. Start"
            f" ArduCopter with: arducopter --model JSON:127.0.0.1 -I0 --home {harness.home}"
        )
    print(
        f"beesight sitl: world {world.name}; camera {harness.camera_url or 'off'}; {how}",
        flush=True,
    )
    try:
        why = harness.serve(args.duration, stop.is_set)
    finally:
        harness.summary().write(out / "sitl_summary.json")
        harness.close()
    counts = ", ".join(f"{k} {v}" for k, v in harness.server.counters().items())
    print(
        f"beesight sitl: ended ({why}) at t={harness.time_s:.1f} s ({counts}); collisions"
        f" {len(harness.collisions)}",
        flush=True,
    )
    return 0


def _sitl(args: argparse.Namespace) -> int:
    import dataclasses
    import time
    from pathlib import Path

    from beesight.sitl.config import load_sim_config
    from beesight.sitl.flights.journal import FlightJournal
    from beesight.sitl.flights.runner import PX4_URLS, SitlRunner
    from beesight.sitl.world.files import load_world

    cfg = load_sim_config(args.config)
    if args.autopilot:
        cfg = dataclasses.replace(cfg, sitl=dataclasses.replace(cfg.sitl, autopilot=args.autopilot))
    world = load_world(args.world or cfg.sitl.world)
    out = Path(args.out or f"runs/sitl-{time.strftime('%Y%m%d-%H%M%S')}")
    if args.backend in ("ardupilot-json", "px4-hil"):
        return _sitl_firmware(args, cfg, world, out)
    px4 = cfg.sitl.autopilot == "px4"
    urls = [
        u
        for u in (
            args.udp if args.udp is not None else (PX4_URLS[0] if px4 else cfg.sitl.mavlink_udp),
            args.tcp if args.tcp is not None else (PX4_URLS[1] if px4 else cfg.sitl.mavlink_tcp),
        )
        if u
    ]
    urls += args.udpout or []
    if args.serial:
        urls.append("pty:" if args.serial == "pty" else args.serial)

    def at_goal() -> None:
        print(f"beesight sitl: goal reached at t={runner.vehicle.time_s:.2f} s", flush=True)
        if args.at_goal == "loiter":
            runner.take_over("LOITER", "goal reached")

    runner = SitlRunner(
        world,
        cfg,
        out / "sitl.tlog",
        urls,
        camera_port=None if args.camera_port < 0 else args.camera_port,
        on_goal=at_goal,
        journal=FlightJournal(out),
    )
    runner.journal.event("start", 0.0, world=world.name, autopilot=cfg.sitl.autopilot)
    stop = _stop_on_signals()
    mode = "lockstep" if args.lockstep else f"real time x{args.speedup:g}"
    endpoints = [
        f"serial {link.address} (a pty: connect to it as to a UART)" if url == "pty:" else str(url)
        for url, link in zip(urls, runner.server.links, strict=True)
    ]
    print(
        f"beesight sitl: {cfg.sitl.autopilot}, world {world.name}, {mode}; MAVLink on "
        f"{', '.join(endpoints)}; "
        f"camera {runner.camera_url or 'off'}; tlog {out / 'sitl.tlog'}",
        flush=True,
    )
    try:
        why = runner.run(args.duration, args.speedup, args.lockstep, stop.is_set)
    finally:
        runner.close()

    runner.summary().write(out / "sitl_summary.json")
    c = runner.server.counters
    print(
        f"beesight sitl: ended ({why}) at t={runner.vehicle.time_s:.1f} s; sent {c['sent']}, "
        f"malformed {c['bad_data'] + c['decode_error']}",
        flush=True,
    )
    return 0


SIM_FIGURES = (
    "landed",
    "collided",
    "min_clearance_m",
    "goal_reached",
    "progress_fraction",
    "flight_time_s",
    "mean_speed_m_s",
    "centring_error_m",
    "latency_ms_median",
    "real_time_factor",
)


def _print_sim(cfg, out: Path, metrics: dict, console_companion: bool) -> None:
    """The flight's figures on the console, and where its report is."""
    print(
        f"beesight sim: {cfg.sitl.world} / {cfg.control.model} / {cfg.vision.flow.method} "
        f"/ seed {cfg.sitl.seed}: {metrics['exit_reason']}"
    )
    for k in SIM_FIGURES:
        if k in metrics:
            print(f"  {k:<20} {metrics[k]}")
    summary = out / "summary.json"
    if console_companion and summary.exists():
        import json

        c = json.loads(summary.read_text())
        lat, link = c["compute_latency"], c["link"]
        measured = "" if lat["measured_ms"] is None else f"{lat['measured_ms']:.2f} ms measured, "
        print(
            f"  companion            latency {c['latency_ms_median']:.1f} ms (compute "
            f"{lat['mode']}: {measured}{lat['charged_ms']:.1f} ms charged); link rx "
            f"{link['rx_packets']} lost {link['rx_lost']}, tx {link['tx_packets']}; states "
            f"{c['failsafe_frames']}"
        )
    print(f"  report: {out / 'report.html'}")


def _sim(args: argparse.Namespace) -> int:
    from beesight.sitl.flights.sim import configure, run_sim

    script = None
    if args.mission:
        from beesight.companion.mission.script import load_script

        script = load_script(args.mission)
        if args.processes:
            raise ConfigError("--mission flies in the lockstep SITL (not with --processes)")
    world = args.world or (script.world if script is not None else None)
    cfg = configure(
        args.config, world, args.model, args.flow, args.seed, args.autopilot, args.nominal
    )
    if args.duration is None and script is not None:
        args.duration = 300.0
    elif args.duration is None:
        from beesight.sitl.world.files import load_world
        from beesight.sitl.world.model import flight_duration_s

        args.duration = flight_duration_s(load_world(cfg.sitl.world), None)
    if args.firmware:
        if args.binary is None:
            raise ConfigError("--firmware needs --binary PATH (the firmware's SITL build)")
        if script is not None or args.processes:
            raise ConfigError("--firmware flies plain avoidance (not with --mission, --processes)")
        from beesight.sitl.firmware.launch import run_firmware

        out, metrics = run_firmware(
            cfg,
            args.binary,
            Path(args.out) if args.out else None,
            args.duration,
            firmware=args.firmware,
            firmware_defaults=[Path(p) for p in args.firmware_defaults or []],
            speedup=args.speedup,
        )
    elif args.processes:
        from beesight.sitl.flights.processes import run_processes

        out, metrics = run_processes(cfg, Path(args.out) if args.out else None, args.duration)
    else:
        out, metrics = run_sim(
            cfg,
            Path(args.out) if args.out else None,
            args.duration,
            video=args.video,
            script=script,
        )
    _print_sim(cfg, out, metrics, console_companion=not args.processes)
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """The SITL's sub-commands under the top-level sub-commands ``sub``."""
    add_bench_commands(sub)
    sm = sub.add_parser("sim", help="a whole SITL flight, written to a run folder with report")
    sm.add_argument("--world", help="built-in world or path (default: [sitl] world)")
    sm.add_argument("--model", help="fuzzy model (default: [control] model)")
    sm.add_argument("--flow", choices=["lucas_kanade", "horn_schunck", "farneback", "dis"])
    sm.add_argument("--seed", type=int, help="draws the flight's conditions ([sitl.randomize])")
    sm.add_argument(
        "--nominal", action="store_true", help="fly the world as written: no conditions drawn"
    )
    sm.add_argument(
        "--autopilot",
        choices=["ardupilot", "px4"],
        help="the simulated autopilot (default: [sitl] autopilot, ardupilot)",
    )
    sm.add_argument(
        "--duration",
        type=float,
        help="avoidance seconds at most (default: the world's goal time_limit_s, else 40; "
        "a mission: 300 for the whole mission)",
    )
    sm.add_argument("--config", help="TOML file overriding config/default.toml")
    sm.add_argument("--out", help="run folder (default runs/sim-WORLD-MODEL-FLOW-sSEED-TIME)")
    sm.add_argument(
        "--mission",
        metavar="FILE",
        help="fly a mission script (a file, or a built-in name such as corner_turn; run(m), its"
        " WORLD unless --world) instead of plain avoidance",
    )
    sm.add_argument("--video", action="store_true", help="also write camera.mp4 with flow")
    sm.add_argument(
        "--firmware",
        choices=["ardupilot", "px4"],
        help="real autopilot firmware in the loop (with --binary): the harness as its physics"
        " and camera, the companion flying it, each a process",
    )
    sm.add_argument(
        "--binary",
        help="the firmware's SITL executable: build/sitl/bin/arducopter, or"
        " build/px4_sitl_default/bin/px4",
    )
    sm.add_argument(
        "--firmware-defaults",
        nargs="+",
        metavar="FILE",
        help="parameter files applied before beesight's own (e.g. ArduPilot's copter.parm)",
    )
    sm.add_argument("--speedup", type=float, default=1.0, help="the firmware's --speedup")
    sm.add_argument(
        "--processes",
        action="store_true",
        help="as deployed: SITL and companion as processes over UDP, real time",
    )
    sm.set_defaults(func=needs_sim(_sim))

    st = sub.add_parser("sitl", help="run the simulated vehicle and autopilot over MAVLink")
    st.add_argument("--world", help="built-in world name or path (default: [sitl] world)")
    st.add_argument("--config", help="TOML file overriding config/default.toml")
    st.add_argument(
        "--autopilot",
        choices=["ardupilot", "px4"],
        help="ArduCopter (udpin:127.0.0.1:14550, tcpin:127.0.0.1:5760) or PX4 (sends to "
        "udp 14540 for the companion and 14550 for a GCS, as PX4 SITL does); "
        "default: [sitl] autopilot",
    )
    st.add_argument("--udp", help="UDP endpoint, e.g. udpin:127.0.0.1:14550 ('' disables)")
    st.add_argument("--tcp", help="TCP endpoint, e.g. tcpin:127.0.0.1:5760 ('' disables)")
    st.add_argument(
        "--udpout",
        action="append",
        help="also push to a listening GCS, e.g. udpout:127.0.0.1:14551",
    )
    st.add_argument(
        "--serial",
        help="also a serial link: 'pty' (a pseudo-terminal; its path is printed, for "
        "beesight fly --connect /dev/pts/N,921600) or a serial device path",
    )
    st.add_argument("--speedup", type=float, default=1.0, help="real-time factor")
    st.add_argument("--lockstep", action="store_true", help="as fast as the CPU allows")
    st.add_argument("--duration", type=float, help="simulated seconds, then exit")
    st.add_argument("--out", help="folder for sitl.tlog (default runs/sitl-TIMESTAMP)")
    st.add_argument(
        "--backend",
        choices=["autopilot", "ardupilot-json", "px4-hil"],
        default="autopilot",
        help="'autopilot': the simulated ArduCopter (default); 'ardupilot-json': the world,"
        " camera and physics for a real ArduCopter SITL over its JSON interface; 'px4-hil':"
        " the same for a real PX4 SITL over simulator_mavlink (TCP 4560)",
    )
    st.add_argument("--json-port", type=int, default=9002, help="UDP port for ardupilot-json")
    st.add_argument("--hil-port", type=int, default=4560, help="TCP port for px4-hil")
    st.add_argument(
        "--at-goal",
        choices=["continue", "loiter"],
        default="continue",
        help="at the world's goal: fly on (default), or take over as a safety pilot would"
        " and switch to LOITER (the companion sees the pilot take over and stops)",
    )
    st.add_argument(
        "--camera-port",
        type=int,
        default=8080,
        help="MJPEG camera on http://127.0.0.1:PORT/stream.mjpg (-1: off)",
    )
    st.set_defaults(func=needs_sim(_sitl))

    world = sub.add_parser("world", help="SITL worlds")
    world_sub = world.add_subparsers(dest="world", required=True)
    wl = world_sub.add_parser("list", help="the built-in worlds")
    wl.set_defaults(func=needs_sim(_world_list))
    wp = world_sub.add_parser("preview", help="start view and top-down map as PNG files")
    wp.add_argument("name", help="built-in world name or path to a world file")
    wp.add_argument("--out", default="previews", help="output folder (default: previews/)")
    wp.add_argument("--time", type=float, default=0.0, help="time for moving obstacles (s)")
    wp.add_argument("--config", help="TOML file overriding config/default.toml")
    wp.set_defaults(func=needs_sim(_world_preview))
