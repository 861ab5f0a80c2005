"""``beesight sim --firmware ardupilot --binary PATH/arducopter``: a whole flight with real
autopilot firmware in the loop, every part a process as on a bench: the harness
(``beesight sitl --backend ardupilot-json``: world, physics, camera, collisions), the
firmware the user built (ArduCopter SITL on the JSON interface), and the companion
(``beesight fly``, connected to the firmware's MAVLink and the harness's camera), which
takes off, avoids for the duration and lands. Then the run folder: metrics, path and report,
from the harness's truth and the companion's own logs.

The firmware is started as ArduPilot's ``sim_vehicle.py`` starts it for an external physics
backend (libraries/SITL/examples/JSON/readme.md): ``--model JSON:127.0.0.1``, ``-I N`` (its
MAVLink SERIAL0 on TCP 5760 + 10 N, its servo packets to UDP 9002 + 10 N), ``--speedup``,
``--home`` (the harness's origin and the world's start heading), ``--serial0 tcp:0`` (start
without waiting for a client) and ``--defaults`` with beesight's parameters for the
harness's quadcopter (``config/firmware/arducopter-json.parm``), after the user's own (for
example ArduPilot's ``Tools/autotest/default_params/copter.parm``) when given. Its working
folder, where it keeps ``eeprom.bin`` and its logs, is the run folder's ``firmware/``.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import struct
import subprocess
import threading
import time
from pathlib import Path

from beesight.companion.loop.stats import LoopSummary
from beesight.companion.mavlink.dialect import mavlink, mavutil
from beesight.config.errors import BeesightError, ConfigError
from beesight.config.schema import CONFIG_DIR
from beesight.sitl.config import SimulationConfig
from beesight.sitl.flights.ports import free_port
from beesight.sitl.flights.processes import (
    CLI,
    fly_command,
    process_metrics,
    write_flight_report,
)
from beesight.sitl.flights.runner import SitlSummary
from beesight.sitl.flights.sim import config_text
from beesight.sitl.world.files import load_world


class FirmwareFlightError(BeesightError):
    """A firmware-in-the-loop flight did not come about (a process failed to start or fly)."""


ARDUCOPTER_PARAMS = CONFIG_DIR / "firmware" / "arducopter-json.parm"
PX4_PARAMS = CONFIG_DIR / "firmware" / "px4-hil.params"
READY_TIMEOUT_S = 150.0  # a real ArduCopter is armable ~42 s after boot (EKF and GPS)


def _port_free(port: int, kind: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_instance(first: int = 0, last: int = 30) -> int:
    """An ArduPilot SITL instance N whose ports (TCP 5760 + 10 N, UDP 9002 + 10 N) are free."""
    for n in range(first, last + 1):
        if _port_free(5760 + 10 * n, socket.SOCK_STREAM) and _port_free(
            9002 + 10 * n, socket.SOCK_DGRAM
        ):
            return n
    raise ConfigError(f"no free ArduPilot SITL instance in {first}..{last}", key="-I")


def arducopter_command(
    binary: Path, instance: int, home: str, defaults: list[Path], speedup: float = 1.0
) -> list[str]:
    """The firmware's own start arguments (see the module docstring)."""
    return [
        str(binary),
        "--model",
        "JSON:127.0.0.1",
        "-I",
        str(instance),
        "--speedup",
        f"{speedup:g}",
        "--home",
        home,
        "--serial0",
        "tcp:0",
        "--defaults",
        ",".join(str(p) for p in defaults),
    ]


def px4_command(binary: Path, instance: int, workdir: Path) -> list[str]:
    """PX4 SITL's own start (``bin/px4 -i N -d -w WORKDIR -s etc/init.d-posix/rcS ETC``, as
    ``Tools/simulation/sitl_multiple_run.sh`` runs it), with its ``etc`` beside ``bin``."""
    etc = binary.parent.parent / "etc"
    return [
        str(binary),
        "-i",
        str(instance),
        "-d",
        "-w",
        str(workdir),
        "-s",
        "etc/init.d-posix/rcS",
        str(etc),
    ]


def free_px4_instance(first: int = 0, last: int = 30) -> int:
    """A PX4 SITL instance N whose ports (simulator TCP 4560 + N, offboard UDP 14540 + N,
    its own 14580 + N and 18570 + N) are free."""
    for n in range(first, last + 1):
        ports = (
            (4560 + n, socket.SOCK_STREAM),
            (14540 + n, socket.SOCK_DGRAM),
            (14580 + n, socket.SOCK_DGRAM),
            (18570 + n, socket.SOCK_DGRAM),
        )
        if all(_port_free(p, k) for p, k in ports):
            return n
    raise ConfigError(f"no free PX4 SITL instance in {first}..{last}", key="-i")


def read_params(path: Path) -> dict[str, int | float]:
    """A parameter file (``NAME VALUE`` lines, # comments), as ArduPilot's and QGC's; a value
    written with a decimal point is a float (PX4 refuses a PARAM_SET of the wrong type)."""
    params: dict[str, int | float] = {}
    for line in path.read_text().splitlines():
        fields = line.split("#", 1)[0].replace(",", " ").split()
        if len(fields) >= 2:
            text = fields[1]
            params[fields[0]] = float(text) if any(c in text for c in ".eE") else int(text)
    return params


def set_px4_params(instance: int, params: dict[str, int | float], timeout_s: float = 60.0) -> dict:
    """PARAM_SET each of ``params`` on PX4's GCS link (UDP 18570 + N, where PX4 SITL listens
    for a ground station) until PARAM_VALUE echoes it; the value each ended at (None: no
    answer, e.g. a stand-in without parameters)."""
    link = mavutil.mavlink_connection(f"udpout:127.0.0.1:{18570 + instance}", source_system=255)
    done: dict[str, float | None] = dict.fromkeys(params)
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline and any(v is None for v in done.values()):
            for name, value in params.items():
                if done[name] is None:
                    kind = (
                        mavlink.MAV_PARAM_TYPE_INT32
                        if isinstance(value, int)
                        else mavlink.MAV_PARAM_TYPE_REAL32
                    )
                    link.mav.param_set_send(1, 1, name.encode(), _param_float(value, kind), kind)
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                m = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
                if m is not None and m.param_id in done:
                    done[m.param_id] = _param_value(m.param_value, m.param_type)
    finally:
        link.close()
    return done


def _param_float(value: float, kind: int) -> float:
    """PX4 sends and takes INT32 parameters as their bytes in the float field (MAVLink's
    byte-wise encoding, ``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``)."""
    if kind == mavlink.MAV_PARAM_TYPE_INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def _param_value(value: float, kind: int) -> float:
    """A PARAM_VALUE's value (INT32 decoded from its bytes)."""
    if kind == mavlink.MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<i", struct.pack("<f", value))[0])
    return float(value)


def _harness_command(
    cfg_path: Path, world: str, port: int, camera_port: int, out: Path, backend: str
):
    return CLI + [
        "sitl",
        "--backend",
        backend,
        "--world",
        world,
        "--json-port" if backend == "ardupilot-json" else "--hil-port",
        str(port),
        "--camera-port",
        str(camera_port),
        "--out",
        str(out),
        "--config",
        str(cfg_path),
    ]


def _ports(px4: bool) -> tuple[int, int, str, str]:
    """(SITL instance, the harness's physics port, the companion's MAVLink URL, backend)."""
    if px4:
        instance = free_px4_instance()
        return instance, 4560 + instance, f"udpin:127.0.0.1:{14540 + instance}", "px4-hil"
    instance = free_instance()
    url = f"tcp:127.0.0.1:{5760 + 10 * instance}"
    return instance, 9002 + 10 * instance, url, "ardupilot-json"


def _home(ready: str) -> str:
    """The home the harness's first line gives ArduCopter (``--home LAT,LON,ALT,YAW``)."""
    if "--home " not in ready:
        raise FirmwareFlightError(f"the harness did not say where home is: {ready.strip()!r}")
    return ready.rsplit("--home ", 1)[-1].strip()


def _px4_params(instance: int, firmware_defaults, applied: dict) -> threading.Thread:
    """PX4's parameters set over MAVLink while the companion connects and waits for PX4's
    estimator (~45 s); what was applied lands in ``applied``."""
    params = {}
    for path in [*(firmware_defaults or []), PX4_PARAMS]:
        params.update(read_params(path))
    setter = threading.Thread(
        target=lambda: applied.update(set_px4_params(instance, params, 30.0)), daemon=True
    )
    setter.start()
    return setter


def _end(procs: list[subprocess.Popen]) -> None:
    """The firmware and the companion stopped (SIGTERM, then kill), then the harness (SIGINT)."""
    harness, others = procs[0], procs[1:]
    for p in reversed(others):
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in reversed(others):
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
    harness.send_signal(signal.SIGINT)
    harness.wait(timeout=30)


def _check_written(out: Path) -> None:
    for what, path, log in (
        ("the harness", out / "sitl" / "sitl_summary.json", None),
        ("the companion", out / "fly" / "summary.json", out / "fly" / "console.txt"),
    ):
        if not path.is_file():
            tail = log.read_text().strip().splitlines()[-1:] if log and log.is_file() else []
            fw = (out / "firmware" / "console.txt").read_text().strip().splitlines()[-2:]
            raise FirmwareFlightError(
                f"{what} wrote no {path.name} (its last words: {tail}; the firmware's: {fw});"
                f" see {out}"
            )


def _metrics(out: Path, world, firmware: str, binary: Path, wall_s: float) -> dict:
    _check_written(out)
    sitl_summary = SitlSummary.read(out / "sitl" / "sitl_summary.json")
    fly_summary = LoopSummary.read(out / "fly" / "summary.json")
    with open(out / "sitl" / "trajectory.csv") as fh:
        traj = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]
    final = sitl_summary.final_position_ned_m
    metrics = process_metrics(
        world,
        sitl_summary,
        fly_summary,
        traj,
        firmware=firmware,
        landed=bool(final) and -final[2] < 0.15,
        flight_time_s=sitl_summary.time_s,
        real_time_factor=round(sitl_summary.time_s / wall_s, 3) if wall_s > 0 else None,
    ).as_dict()
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    write_flight_report(out, world, traj, "firmware")
    return metrics


def _fly(procs: list, command: list[str], env: dict, duration_s: float, out: Path) -> None:
    """``beesight fly`` to the end (landing after), its console in ``fly/console.txt``."""
    fly = subprocess.Popen(
        [*command, "--land", "--ready-timeout", f"{READY_TIMEOUT_S:g}"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    procs.append(fly)
    try:
        console, _ = fly.communicate(timeout=duration_s + READY_TIMEOUT_S + 120)
    except subprocess.TimeoutExpired:
        fly.kill()
        console, _ = fly.communicate()
    (out / "fly" / "console.txt").write_text(console)


def run_firmware(
    cfg: SimulationConfig,
    binary: str | Path,
    out: Path | None,
    duration_s: float,
    firmware: str = "ardupilot",
    firmware_defaults: list[Path] | None = None,
    speedup: float = 1.0,
) -> tuple[Path, dict]:
    """The flight (see the module docstring); the run folder and its metrics."""
    if firmware not in ("ardupilot", "px4"):
        raise ConfigError(f"one of 'ardupilot', 'px4'; got {firmware!r}", key="--firmware")
    binary = Path(binary).resolve()
    if not (binary.is_file() and os.access(binary, os.X_OK)):
        raise ConfigError("not an executable file", source=str(binary), key="--binary")
    world = load_world(cfg.sitl.world)
    out = out or Path("runs") / (
        f"sim-firmware-{firmware}-{world.name}-{cfg.control.model}-{time.strftime('%Y%m%d-%H%M%S')}"
    )
    for sub in ("sitl", "firmware", "fly"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    cfg_path = out / "config.toml"
    cfg_path.write_text(config_text(cfg))
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    px4 = firmware == "px4"
    instance, sim_port, connect, backend = _ports(px4)
    camera_port = free_port(socket.SOCK_STREAM)
    started = time.monotonic()
    harness = subprocess.Popen(
        _harness_command(cfg_path, cfg.sitl.world, sim_port, camera_port, out / "sitl", backend),
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    procs: list[subprocess.Popen] = [harness]
    try:
        ready = harness.stdout.readline()  # the harness listens: its first line
        home = None if px4 else _home(ready)  # PX4 takes its home from the simulator
        with open(out / "firmware" / "console.txt", "w") as fw_log:
            if px4:
                cmd = px4_command(binary, instance, out / "firmware")
                fw_env = dict(env, PX4_SYS_AUTOSTART="10016", PX4_SIM_SPEED_FACTOR=f"{speedup:g}")
            else:
                defaults = [*(firmware_defaults or []), ARDUCOPTER_PARAMS]
                cmd = arducopter_command(binary, instance, home, defaults, speedup)
                fw_env = env
            procs.append(
                subprocess.Popen(
                    cmd, cwd=out / "firmware", env=fw_env, stdout=fw_log, stderr=subprocess.STDOUT
                )
            )
            applied: dict = {}
            setter = _px4_params(instance, firmware_defaults, applied) if px4 else None
            camera = f"http://127.0.0.1:{camera_port}/stream.mjpg"
            takeoff_m = cfg.control.altitude.target_height_m
            _fly(
                procs,
                fly_command(connect, camera, out / "fly", duration_s, cfg_path, takeoff_m),
                env,
                duration_s,
                out,
            )
            if setter is not None:
                setter.join(timeout=35.0)
                (out / "firmware" / "params_applied.json").write_text(json.dumps(applied, indent=2))
            wall_s = time.monotonic() - started
            _end(procs)
    finally:
        if harness.poll() is None:  # an error above: stop everything
            wall_s = time.monotonic() - started
            _end(procs)
    return out, _metrics(out, world, firmware, binary, wall_s)
