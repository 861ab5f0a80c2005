"""The ``beesight`` command. Subcommands import their stage lazily, so ``--help`` is instant."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from vision.errors import BeesightError, ConfigError

STARTED_S = time.monotonic()  # when the command began (after the interpreter's start)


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


def _bench_render(args: argparse.Namespace) -> int:
    from sitl import bench_render
    from sitl.config import load_sim_config

    bench_render.run(load_sim_config(args.config), frames=args.frames)
    return 0


def _bench_sitl(args: argparse.Namespace) -> int:
    from sitl import bench_sitl
    from sitl.config import load_sim_config

    bench_sitl.run(load_sim_config(args.config), seconds=args.seconds)
    return 0


def _bench_companion(args: argparse.Namespace) -> int:
    from sitl import bench_companion

    bench_companion.run(args.world, args.seconds)
    return 0


def _bench_flights(args: argparse.Namespace) -> int:
    import time

    from sitl.batch import run_batch
    from sitl.world_file import builtin_world_names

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
    )
    return 0


def _bench_missions(args: argparse.Namespace) -> int:
    import time

    from companion.script import example_missions
    from sitl.batch import run_batch
    from sitl.sim import configure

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

    from sitl import bench_faults

    out = Path(args.out or f"runs/bench-faults-{time.strftime('%Y%m%d-%H%M%S')}")
    bench_faults.run(args.worlds, args.faults, args.duration, out)
    return 0


def _bench_soak(args: argparse.Namespace) -> int:
    from sitl import bench_soak

    bench_soak.run(args.world, args.minutes)
    return 0


def _world_preview(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sitl.config import load_sim_config
    from sitl.preview import preview

    view, top = preview(args.name, load_sim_config(args.config), Path(args.out), args.time)
    print(f"start view: {view}\nmap:        {top}")
    return 0


def _world_list(args: argparse.Namespace) -> int:
    from sitl.world_file import builtin_world_names, load_world

    for name in builtin_world_names():
        print(f"{name:<24} {load_world(name).description}")
    return 0


def _sitl_json(world, port: int) -> int:
    import math
    import signal

    from sitl.ardupilot_json import JsonPhysicsServer
    from sitl.dynamics import QuadDynamics

    n, e, _ = world.start.position_ned_m
    yaw = math.radians(world.start.yaw_deg)
    server = JsonPhysicsServer(
        lambda rate: QuadDynamics(rate_hz=rate, start_ned_m=(n, e, 0.0), start_yaw_rad=yaw),
        port=port,
    )
    stop = {"flag": False}
    signal.signal(signal.SIGINT, lambda *_: stop.update(flag=True))
    signal.signal(signal.SIGTERM, lambda *_: stop.update(flag=True))
    print(
        f"beesight sitl: JSON physics for ArduPilot SITL on udp 127.0.0.1:{server.port}, "
        f"world {world.name}. Start ArduCopter with: arducopter --model JSON:127.0.0.1 "
        f"-I0 --home -35.363261,149.165230,584,{world.start.yaw_deg:g}",
        flush=True,
    )
    try:
        server.serve(lambda: stop["flag"])
    finally:
        server.close()
    print(f"beesight sitl: ended after {server.frames} physics frames", flush=True)
    return 0


def _sitl(args: argparse.Namespace) -> int:
    import dataclasses
    import signal
    import time
    from pathlib import Path

    from sitl.config import load_sim_config
    from sitl.journal import FlightJournal
    from sitl.runner import PX4_URLS, SitlRunner
    from sitl.world_file import load_world

    cfg = load_sim_config(args.config)
    if args.autopilot:
        cfg = dataclasses.replace(cfg, sitl=dataclasses.replace(cfg.sitl, autopilot=args.autopilot))
    world = load_world(args.world or cfg.sitl.world)
    if args.backend == "ardupilot-json":
        return _sitl_json(world, args.json_port)
    out = Path(args.out or f"runs/sitl-{time.strftime('%Y%m%d-%H%M%S')}")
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
    stop = {"flag": False}

    def on_signal(signum, _frame):
        stop["flag"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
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
        why = runner.run(args.duration, args.speedup, args.lockstep, lambda: stop["flag"])
    finally:
        runner.close()
    import json

    (out / "sitl_summary.json").write_text(json.dumps(runner.summary(), indent=2))
    c = runner.server.counters
    print(
        f"beesight sitl: ended ({why}) at t={runner.vehicle.time_s:.1f} s; sent {c['sent']}, "
        f"malformed {c['bad_data'] + c['decode_error']}",
        flush=True,
    )
    return 0


def _fly(args: argparse.Namespace) -> int:
    import logging

    from companion.mission import Mission

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    mission = Mission(
        args.connect, args.camera, args.config, log_dir=Path(args.log_dir) if args.log_dir else None
    )
    try:
        print(
            f"beesight fly: autopilot {mission.state.kind.value} in {mission.state.mode}; "
            f"logs in {mission.log_dir}",
            flush=True,
        )
        if args.takeoff is not None:
            mission.wait_ready()
            mission.set_mode("OFFBOARD" if mission.is_px4 else "GUIDED")
            mission.arm()
            mission.takeoff(args.takeoff)
        reason = mission.avoid(
            seconds=args.duration, record=Path(args.record) if args.record else None
        )
        print(f"beesight fly: ended ({reason.value}); {mission.last_summary}", flush=True)
        steps = ", ".join(f"{name} {seconds:.3f} s" for name, seconds in mission.startup)
        first = mission.first_setpoint_s
        since = f"; first setpoint {first - STARTED_S:.3f} s after start" if first else ""
        print(f"beesight fly: start-up: {steps}{since}", flush=True)
        if args.land and not mission.stopped_by_signal and mission.state.armed:
            mission.land()
    finally:
        mission.close()
    return 0


def _replay(args: argparse.Namespace) -> int:
    from companion.config import load_config
    from companion.replay import replay

    rows = replay(args.video, load_config(args.config), Path(args.out) if args.out else None)
    print(f"beesight replay: {len(rows)} frames" + (f" -> {args.out}" if args.out else ""))
    return 0


def _sim(args: argparse.Namespace) -> int:
    from sitl.sim import configure, run_sim

    script = None
    if args.mission:
        from companion.script import load_script

        script = load_script(args.mission)
        if args.processes:
            raise ConfigError("--mission flies in the lockstep SITL (not with --processes)")
    world = args.world or (script.world if script is not None else None)
    cfg = configure(
        args.config, world, args.model, args.flow, args.seed, args.autopilot, args.nominal
    )
    if args.duration is None:
        args.duration = 300.0 if script is not None else 40.0
    if args.processes:
        from sitl.processes import run_processes

        out, metrics = run_processes(cfg, Path(args.out) if args.out else None, args.duration)
    else:
        out, metrics = run_sim(
            cfg,
            Path(args.out) if args.out else None,
            args.duration,
            video=args.video,
            script=script,
        )
    print(
        f"beesight sim: {cfg.sitl.world} / {cfg.control.model} / {cfg.vision.flow.method} "
        f"/ seed {cfg.sitl.seed}: {metrics['exit_reason']}"
    )
    for k in (
        "collided",
        "min_clearance_m",
        "goal_reached",
        "progress_fraction",
        "flight_time_s",
        "mean_speed_m_s",
        "centring_error_m",
        "real_time_factor",
    ):
        if k in metrics:
            print(f"  {k:<20} {metrics[k]}")
    summary = out / "summary.json"
    if not args.processes and summary.exists():
        import json

        c = json.loads(summary.read_text())
        lat, link = c["compute_latency"], c["link"]
        print(
            f"  companion            latency {c['latency_ms_median']:.1f} ms (compute "
            f"{lat['mode']}: {lat['measured_ms'] or 0:.2f} ms measured, {lat['charged_ms']:.1f}"
            f" ms charged); link rx {link['rx_packets']} lost {link['rx_lost']}, tx "
            f"{link['tx_packets']}; states {c['failsafe_frames']}"
        )
    print(f"  report: {out / 'report.html'}")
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
    br = bench_sub.add_parser("render", help="virtual camera rendering per built-in world")
    br.add_argument("--config", help="TOML file overriding config/default.toml")
    br.add_argument("--frames", type=int, default=200)
    br.set_defaults(func=_bench_render)
    bs = bench_sub.add_parser("sitl", help="simulated seconds per wall second")
    bs.add_argument("--config", help="TOML file overriding config/default.toml")
    bs.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per case")
    bs.set_defaults(func=_bench_sitl)
    bcp = bench_sub.add_parser("companion", help="frame-to-setpoint latency, multi-process")
    bcp.add_argument("--world", default="straight_corridor")
    bcp.add_argument("--seconds", type=float, default=20.0)
    bcp.set_defaults(func=_bench_companion)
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
    bf.add_argument("--duration", type=float, default=40.0)
    bf.add_argument("--jobs", type=int, help="local worker processes (default: all cores)")
    bf.add_argument("--ray", help="Ray cluster address, or 'local' for a local Ray instance")
    bf.add_argument("--config", help="TOML file overriding config/default.toml")
    bf.add_argument("--out", help="output folder (default runs/bench-flights-TIMESTAMP)")
    bf.set_defaults(func=_bench_flights)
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
    bmi.set_defaults(func=_bench_missions)
    bfa = bench_sub.add_parser("faults", help="fault matrix: each fault, separate processes")
    bfa.add_argument("--worlds", nargs="+", default=["straight_corridor", "pillars"])
    bfa.add_argument("--faults", nargs="+", help="subset of fault names (default: all)")
    bfa.add_argument("--duration", type=float, default=18.0, help="avoidance seconds per cell")
    bfa.add_argument("--out", help="output folder (default runs/bench-faults-TIMESTAMP)")
    bfa.set_defaults(func=_bench_faults)
    bso = bench_sub.add_parser("soak", help="a long lockstep flight, memory and time sampled")
    bso.add_argument(
        "--world",
        default="straight_corridor",
        help="flown there and back (default straight_corridor)",
    )
    bso.add_argument("--minutes", type=float, default=30.0, help="simulated minutes")
    bso.set_defaults(func=_bench_soak)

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
        help="avoidance seconds at most (default 40; a mission: 300 for the whole mission)",
    )
    sm.add_argument("--config", help="TOML file overriding config/default.toml")
    sm.add_argument("--out", help="run folder (default runs/sim-WORLD-MODEL-FLOW-sSEED-TIME)")
    sm.add_argument(
        "--mission",
        metavar="FILE",
        help="fly a mission script (run(m); its WORLD unless --world) instead of plain avoidance",
    )
    sm.add_argument("--video", action="store_true", help="also write camera.mp4 with flow")
    sm.add_argument(
        "--processes",
        action="store_true",
        help="as deployed: SITL and companion as processes over UDP, real time",
    )
    sm.set_defaults(func=_sim)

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
    fl.add_argument("--land", action="store_true", help="land at the end")
    fl.add_argument("--log-dir", help="folder for this flight's logs")
    fl.add_argument("--record", help="save the camera's frames as a video (.avi) for replay")
    fl.set_defaults(func=_fly)

    rp = sub.add_parser("replay", help="a recorded video through vision and control, as CSV")
    rp.add_argument("video", help="video file (e.g. recorded with beesight fly --record)")
    rp.add_argument("--out", help="CSV of the L/M/R series and commands")
    rp.add_argument("--config", help="TOML file overriding config/default.toml")
    rp.set_defaults(func=_replay)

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
        choices=["autopilot", "ardupilot-json"],
        default="autopilot",
        help="'autopilot': the simulated ArduCopter (default); 'ardupilot-json':"
        " physics for a real ArduCopter SITL over its JSON interface",
    )
    st.add_argument("--json-port", type=int, default=9002, help="UDP port for ardupilot-json")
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
    st.set_defaults(func=_sitl)

    world = sub.add_parser("world", help="SITL worlds")
    world_sub = world.add_subparsers(dest="world", required=True)
    wl = world_sub.add_parser("list", help="the built-in worlds")
    wl.set_defaults(func=_world_list)
    wp = world_sub.add_parser("preview", help="start view and top-down map as PNG files")
    wp.add_argument("name", help="built-in world name or path to a world file")
    wp.add_argument("--out", default="previews", help="output folder (default: previews/)")
    wp.add_argument("--time", type=float, default=0.0, help="time for moving obstacles (s)")
    wp.add_argument("--config", help="TOML file overriding config/default.toml")
    wp.set_defaults(func=_world_preview)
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
