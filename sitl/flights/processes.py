"""``beesight sim --processes``: the flight as deployed. ``beesight sitl`` (autopilot,
vehicle, MJPEG camera) and ``beesight fly`` (the companion) run as separate processes, in
real time, talking MAVLink over loopback UDP; the run folder gathers both sides' logs."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from beesight.companion.loop.stats import LoopSummary
from beesight.companion.report import write_report
from beesight.sitl.config import SimulationConfig
from beesight.sitl.flights.journal import EVENTS_FILE as JOURNAL_EVENTS
from beesight.sitl.flights.journal import read_events
from beesight.sitl.flights.metrics import FlightMetrics
from beesight.sitl.flights.monitor import SitlSummary
from beesight.sitl.flights.ports import free_port
from beesight.sitl.flights.sim import config_text
from beesight.sitl.flights.truth_log import (
    TRUTH_MCAP,
    unix_minus_companion_s,
    unix_minus_sitl_s,
    write_sitl_json,
    write_truth_mcap,
)
from beesight.sitl.world.files import load_world

CLI = [sys.executable, "-m", "beesight.companion.cli"]


def sitl_command(
    world: str,
    udp: int,
    camera_port: int,
    out: Path,
    config: Path | None = None,
    autopilot: str = "ardupilot",
) -> list[str]:
    """``beesight sitl`` on loopback ports, for a child process. ArduCopter listens on
    ``udp``; PX4, as PX4 SITL does, sends to the companion listening there."""
    direction = "udpout" if autopilot == "px4" else "udpin"
    cmd = CLI + [
        "sitl",
        "--autopilot",
        autopilot,
        "--at-goal",
        "loiter",
        "--world",
        world,
        "--udp",
        f"{direction}:127.0.0.1:{udp}",
        "--tcp",
        "",
        "--camera-port",
        str(camera_port),
        "--out",
        str(out),
    ]
    return cmd + (["--config", str(config)] if config else [])


def fly_command(
    connect: str,
    camera: str,
    log_dir: Path,
    duration_s: float,
    config: Path | None = None,
    takeoff_m: float = 1.5,
) -> list[str]:
    """``beesight fly`` that takes off and avoids for ``duration_s``."""
    cmd = CLI + [
        "fly",
        "--connect",
        connect,
        "--camera",
        camera,
        "--takeoff",
        str(takeoff_m),
        "--duration",
        str(duration_s),
        "--log-dir",
        str(log_dir),
    ]
    return cmd + (["--config", str(config)] if config else [])


def run_processes(
    cfg: SimulationConfig, out: Path | None, duration_s: float, fly_args: tuple[str, ...] = ()
) -> tuple[Path, dict]:
    """The SITL and ``beesight fly`` (with ``fly_args``) as processes; the run folder and its
    metrics."""
    world = load_world(cfg.sitl.world)
    out = out or Path("runs") / (
        f"sim-processes-{world.name}-{cfg.control.model}-{time.strftime('%Y%m%d-%H%M%S')}"
    )
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(config_text(cfg))
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    udp, cam = free_port(), free_port(socket.SOCK_STREAM)
    config = out / "config.toml"
    sitl = subprocess.Popen(
        sitl_command(cfg.sitl.world, udp, cam, out / "sitl", config, cfg.sitl.autopilot),
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        sitl.stdout.readline()
        fly = subprocess.Popen(
            fly_command(
                f"{'udpin' if cfg.sitl.autopilot == 'px4' else 'udpout'}:127.0.0.1:{udp}",
                f"http://127.0.0.1:{cam}/stream.mjpg",
                out / "fly",
                duration_s,
                config,
                takeoff_m=cfg.control.altitude.target_height_m,
            )
            + list(fly_args),
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        # at the goal the SITL takes over (LOITER), as a safety pilot would at the end of the
        # range; the companion sees it and stops commanding, then is asked to end (SIGINT)
        threading.Thread(
            target=_drain, args=(sitl, out / "sitl" / "console.txt"), daemon=True
        ).start()
        watcher = threading.Thread(
            target=_end_at_goal, args=(out / "sitl" / JOURNAL_EVENTS, sitl, fly), daemon=True
        )
        watcher.start()
        try:
            console, _ = fly.communicate(timeout=duration_s + 180)
        except subprocess.TimeoutExpired:
            fly.kill()
            console, _ = fly.communicate()
        (out / "fly" / "console.txt").write_text(console)
    finally:
        sitl.send_signal(signal.SIGINT)
        sitl.wait(timeout=30)
    sitl_summary = SitlSummary.read(out / "sitl" / "sitl_summary.json")
    fly_summary = LoopSummary.read(out / "fly" / "summary.json")
    with open(out / "sitl" / "trajectory.csv") as fh:
        traj = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]
    metrics = process_metrics(world, sitl_summary, fly_summary, traj).as_dict()
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    write_flight_report(out, world, traj, "processes")
    return out, metrics


def _drain(proc: subprocess.Popen, path: Path) -> None:
    """A process's console, to a file as it comes (its pipe never fills)."""
    with open(path, "a") as fh:
        for line in proc.stdout:
            fh.write(line)
            fh.flush()


def _end_at_goal(events: Path, sitl: subprocess.Popen, fly: subprocess.Popen) -> None:
    """At the goal, the SITL's journal event (``{"event": "goal"}``), the SITL has taken
    over (LOITER); the companion sees it within a heartbeat and stops; then it is asked to end
    (SIGINT)."""
    seen = 0
    while fly.poll() is None and sitl.poll() is None:
        for record in read_events(events)[seen:]:
            seen += 1
            if record.get("event") == "goal":
                time.sleep(1.5)
                if fly.poll() is None:
                    fly.send_signal(signal.SIGINT)
                return
        time.sleep(0.2)


def process_metrics(
    world, sitl_summary: SitlSummary, fly_summary: LoopSummary, traj: list[dict], **extra
) -> FlightMetrics:
    """A process run's figures from the SITL's summary and trajectory and the companion's
    summary (``extra``: the firmware's fields, or a real-time factor)."""
    airborne = [r for r in traj if -r["down_m"] > 0.3]
    speed = [math.hypot(r["vn_m_s"], r["ve_m_s"]) for r in airborne]
    progress = None
    goal_reached = False
    if world.goal is not None and airborne:
        g = world.goal
        d0 = g.remaining_m((airborne[0]["north_m"], airborne[0]["east_m"])) or 1.0
        d1 = g.remaining_m((airborne[-1]["north_m"], airborne[-1]["east_m"]))
        goal_reached = sitl_summary.goal_reached_s is not None
        progress = 1.0 if goal_reached else max(0.0, 1.0 - d1 / d0)
    first = sitl_summary.collisions[0] if sitl_summary.collisions else None
    path = sum(
        math.hypot(b["north_m"] - a["north_m"], b["east_m"] - a["east_m"])
        for a, b in zip(airborne, airborne[1:], strict=False)
    )
    return FlightMetrics(
        exit_reason="goal_reached" if goal_reached else (fly_summary.exit_reason or ""),
        collided=first is not None,
        collision_t_s=None if first is None else first["t_s"],
        collision_with="" if first is None else first["with"],
        collision_ne_m=None if first is None else tuple(first["position_ned_m"][:2]),
        min_clearance_m=sitl_summary.min_clearance_m,
        goal_reached=goal_reached,
        progress_fraction=progress,
        flight_time_s=extra.pop("flight_time_s", None)
        or ((airborne[-1]["t_s"] - airborne[0]["t_s"]) if airborne else 0.0),
        path_length_m=path,
        mean_speed_m_s=float(np.mean(speed)) if speed else 0.0,
        max_speed_m_s=float(np.max(speed)) if speed else 0.0,
        centring_error_m=None,
        lateral_effort_m_s=None,
        needless_sidesteps=None,
        real_time_factor=extra.pop("real_time_factor", 1.0),
        collisions=len(sitl_summary.collisions),
        companion_exit_reason=fly_summary.exit_reason,
        latency_ms_median=fly_summary.latency_ms_median,
        latency_ms_p99=fly_summary.latency_ms_p99,
        companion_rss_mb_peak=fly_summary.rss_mb_peak,
        **extra,
    )


def write_flight_report(out: Path, world, traj: list[dict], kind: str) -> None:
    """``sitl.json`` (the world; the autopilot's home where the truth began, on the ground;
    the SITL's clock tied to the companion's through their Unix times), ``sitl/truth.mcap``
    and ``report.html`` from the run's files."""
    origin = (traj[0]["north_m"], traj[0]["east_m"], traj[0]["down_m"]) if traj else None
    sitl_unix = unix_minus_sitl_s(out / "sitl")
    fly_unix = unix_minus_companion_s(out / "fly")
    offset = None if sitl_unix is None or fly_unix is None else sitl_unix - fly_unix
    if sitl_unix is not None and origin is not None:
        write_truth_mcap(out / "sitl" / TRUTH_MCAP, world, traj, sitl_unix, origin)
    write_sitl_json(out, world, offset, origin and origin[:2], kind)
    write_report(out)
