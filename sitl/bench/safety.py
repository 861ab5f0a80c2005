"""``beesight bench safety``: every way a flight can end badly, on the simulated ArduCopter and
the simulated PX4, with the SITL and the companion as separate processes on real sockets.

Each row starts ``beesight sitl`` and the companion (``beesight fly``, or a mission script for
the turn and route phases), waits for the phase the companion announces on its console, and
injects one fault from outside: a signal, an exception or a stall (``--fault-hooks``:
SIGUSR1 / SIGUSR2 into the running loop), a frozen or a 3x-rate camera (a proxy on the MJPEG
stream), a ground station's mode change on the SITL's TCP port, the height stream dropped by
a proxy on the MAVLink link, or kill -9. It is judged from the SITL's own journal (the truth
trajectory, and every command that reached the autopilot with its sender):

- time from the fault to a truth speed under 0.1 m/s, and the distance flown after it;
- companion commands (setpoints, mode / land / take-off / arm commands) after a takeover;
- whether the companion's run folder is intact (run.json finished, summary.json, the log).

kill -9 leaves nothing to stop the vehicle: its row shows the autopilot's own timeout.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from beesight.companion.mavlink.dialect import mavlink
from beesight.companion.mavlink.modes import ENGAGED_MODES, Autopilot, Mode
from beesight.sitl.bench.safety_peers import Console, Gcs
from beesight.sitl.faults import CameraFaultProxy, CameraFaults, LinkFaults, UdpFaultProxy
from beesight.sitl.flights.journal import read_journal
from beesight.sitl.flights.ports import free_port
from beesight.sitl.flights.processes import CLI, fly_command, sitl_command

STOPPED_M_S = 0.1
STOP_WITHIN_S = 1.0
FLOWN_AFTER_M = 1.0
OBSERVE_S = 5.0  # after the fault: what the vehicle does
PHASES = ("startup", "takeoff", "avoid", "turn", "route", "land")
MISSION_PHASES = ("turn", "route")
DELAY_S = {"startup": 0.0, "takeoff": 0.4, "avoid": 2.5, "turn": 0.3, "route": 2.5, "land": 0.5}
MODE_COMMANDS = {
    mavlink.MAV_CMD_DO_SET_MODE,
    mavlink.MAV_CMD_NAV_LAND,
    mavlink.MAV_CMD_NAV_TAKEOFF,
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
}
KNOW_WITHIN_S = 0.15  # a 10 Hz heartbeat's period and loopback latency
SAFETY_MISSION = Path(__file__).with_name("safety_mission.py")


@dataclass(frozen=True)
class Case:
    name: str
    phase: str
    kind: str  # signal, exception, stall, frozen, rate3x, pilot, gcs_guided, height_stall, kill9

    @property
    def label(self) -> str:
        return f"{self.name}@{self.phase}"


def cases() -> list[Case]:
    out = [Case(s.lower(), p, "signal") for s in ("SIGTERM", "SIGINT") for p in PHASES]
    out += [
        Case("exception", "avoid", "exception"),
        Case("stall_1s", "avoid", "stall"),
        Case("frozen_camera", "avoid", "frozen"),
        Case("camera_3x", "avoid", "rate3x"),
    ]
    out += [Case("pilot_mode", p, "pilot") for p in PHASES if p != "startup"]
    out += [
        Case("gcs_guided_after_takeover", "avoid", "gcs_guided"),
        Case("height_stall", "takeoff", "height_stall"),
        Case("kill9", "avoid", "kill9"),
    ]
    return out


def _msg_id(datagram: bytes) -> int | None:
    if len(datagram) >= 10 and datagram[0] == 0xFD:
        return int.from_bytes(datagram[7:10], "little")
    if len(datagram) >= 6 and datagram[0] == 0xFE:
        return datagram[5]
    return None


def _companion(case: Case, autopilot: str, connect: str, camera: str, log_dir: Path):
    if case.phase in MISSION_PHASES:
        return [
            sys.executable,
            str(SAFETY_MISSION),
            "--connect",
            connect,
            "--camera",
            camera,
            "--log-dir",
            str(log_dir),
        ]
    # --land as a user flies it: a land after a takeover or a signal would be a command
    duration = 4.0 if case.phase == "land" else 20.0
    return fly_command(connect, camera, log_dir, duration) + ["--fault-hooks", "--land"]


def _inject(case: Case, autopilot: str, fly, cam_proxy, stalled: threading.Event, tcp: int):
    """The case's fault, now; a pilot's or a ground station's mode change returns its Gcs."""
    gcs = None
    if case.kind == "signal":
        fly.send_signal(getattr(signal, case.name.upper()))
    elif case.kind == "exception":
        fly.send_signal(signal.SIGUSR1)
    elif case.kind == "stall":
        fly.send_signal(signal.SIGUSR2)
    elif case.kind == "frozen":
        cam_proxy.frozen = True
    elif case.kind == "rate3x":
        fly.send_signal(signal.SIGTERM)  # the stop, at 3x the frame rate all along
    elif case.kind in ("pilot", "gcs_guided"):
        gcs = Gcs(tcp)
        gcs.set_mode(autopilot, Mode.LOITER)
        if case.kind == "gcs_guided":
            time.sleep(1.0)
            gcs.set_mode(autopilot, Autopilot(autopilot).engaged_mode)
    elif case.kind == "height_stall":
        stalled.set()
    elif case.kind == "kill9":
        fly.kill()
    return gcs


def run_case(case: Case, autopilot: str, tmp: Path) -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    udp, tcp, cam = free_port(), free_port(socket.SOCK_STREAM), free_port(socket.SOCK_STREAM)
    px4 = autopilot == "px4"
    stalled = threading.Event()
    link_proxy = cam_proxy = gcs = None
    sitl_udp = udp
    if case.kind == "height_stall":
        # the height stream (LOCAL_POSITION_NED, id 32) to the companion, cut by a proxy:
        # ArduCopter listens (the companion is the proxy's client); PX4 sends to the
        # companion (the SITL is the proxy's client and the companion its upstream)
        def drop(datagram: bytes, inbound: bool) -> bool:
            to_companion = inbound if px4 else not inbound
            return stalled.is_set() and to_companion and _msg_id(datagram) == 32

        link_proxy = UdpFaultProxy(("127.0.0.1", udp), LinkFaults(), drop_if=drop)
        if px4:
            sitl_udp = link_proxy.port
    cmd = sitl_command("straight_corridor", sitl_udp, cam, tmp / "sitl", autopilot=autopilot)
    cmd[cmd.index("--tcp") + 1] = f"tcpin:127.0.0.1:{tcp}"
    sitl = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True)
    fault_unix = takeover_unix = None
    try:
        sitl.stdout.readline()
        connect = f"{'udpin' if px4 else 'udpout'}:127.0.0.1:{udp}"
        camera = f"http://127.0.0.1:{cam}/stream.mjpg"
        if link_proxy is not None and not px4:
            connect = f"udpout:127.0.0.1:{link_proxy.port}"
        if case.kind in ("frozen", "rate3x"):
            multiple = 3 if case.kind == "rate3x" else 1
            cam_proxy = CameraFaultProxy(camera, CameraFaults(rate_multiple=multiple))
            camera = cam_proxy.url
        fly = subprocess.Popen(
            _companion(case, autopilot, connect, camera, tmp / "fly"),
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        console = Console(fly)
        seen = console.wait_for(f"phase {case.phase}", 120.0)
        if seen is None:
            fly.kill()
            return _row(case, autopilot, tmp, None, None, console, fly, "phase never reached")
        time.sleep(max(0.0, seen + DELAY_S[case.phase] - time.time()))
        fault_unix = time.time()
        gcs = _inject(case, autopilot, fly, cam_proxy, stalled, tcp)
        takeover_unix = fault_unix if gcs is not None else None
        time.sleep(OBSERVE_S)
        if fly.poll() is None:
            fly.send_signal(signal.SIGINT)
        try:
            fly.wait(timeout=30)
        except subprocess.TimeoutExpired:
            fly.kill()
        return _row(case, autopilot, tmp, fault_unix, takeover_unix, console, fly, None)
    finally:
        for p in (link_proxy, cam_proxy, gcs):
            if p is not None:
                p.close()
        sitl.send_signal(signal.SIGINT)
        try:
            sitl.wait(timeout=30)
        except subprocess.TimeoutExpired:
            sitl.kill()


def _speed(r: dict, horizontal: bool) -> float:
    v = (r["vn_m_s"], r["ve_m_s"]) if horizontal else (r["vn_m_s"], r["ve_m_s"], r["vd_m_s"])
    return math.hypot(*v)


def stop_figures(points, fault_unix: float, horizontal: bool) -> tuple[float | None, float]:
    """(seconds from the fault until the truth speed is under 0.1 m/s, metres flown until
    then); None when it never stopped. ``points``: (unix time, journal trajectory row)."""
    after = [(t, r) for t, r in points if t >= fault_unix - 0.05]
    flown = 0.0
    for (t0, a), (_, b) in itertools.pairwise(after):
        if _speed(a, horizontal) < STOPPED_M_S:
            return max(0.0, t0 - fault_unix), flown
        d = [b["north_m"] - a["north_m"], b["east_m"] - a["east_m"]]
        if not horizontal:
            d.append(b["down_m"] - a["down_m"])
        flown += math.hypot(*d)
    return None, flown


def _logs_intact(folder: Path) -> bool:
    try:
        run = json.loads((folder / "run.json").read_text())
        log_ok = (folder / "companion.log").stat().st_size > 0
        summary = folder / "summary.json"
        summary_ok = json.loads(summary.read_text()) is not None if summary.exists() else True
        return bool(run.get("finished")) and log_ok and summary_ok
    except (OSError, ValueError):
        return False


def _row(case, autopilot, tmp, fault_unix, takeover_unix, console, fly, error) -> dict:
    j = read_journal(tmp / "sitl")
    start = j.of("start")
    base = start[0]["unix_s"] if start else 0.0
    points = [(base + r["t_s"], r) for r in j.trajectory]
    row = {"autopilot": autopilot, "fault": case.label, "error": error}
    if fault_unix is None:
        return row | {"verdict": "FAIL", "failures": [error or "no fault"]}
    horizontal = case.phase == "land"  # landing goes on descending: the autopilot's LAND
    stop_s, flown_m = stop_figures(points, fault_unix, horizontal)
    after_takeover = None
    if takeover_unix is not None:
        # when the autopilot obeyed the pilot, and then one heartbeat period (the companion
        # asks for 10 Hz) plus loopback latency: from then on the companion knew
        switched = next(
            (
                e["unix_s"]
                for e in j.of("mode")
                if e["unix_s"] >= takeover_unix - 0.05 and e["mode"] not in ENGAGED_MODES
            ),
            takeover_unix,
        )
        row["takeover_known_s"] = round(switched + KNOW_WITHIN_S - fault_unix, 2)
        after_takeover = 0
        for e in j.of("rx"):
            if e["comp"] != 191 or e["unix_s"] <= switched + KNOW_WITHIN_S:
                continue
            moving_or_mode = e["msg"] in ("SET_POSITION_TARGET_LOCAL_NED", "SET_MODE")
            after_takeover += moving_or_mode or e.get("command") in MODE_COMMANDS
    killed = case.kind == "kill9"
    # the autopilot's modes after the fault: the stop path's hand-over (or the pilot's mode)
    row["modes_after"] = [
        e["mode"] for e in j.of("mode") if e["unix_s"] >= fault_unix - 0.05 and e["armed"]
    ]
    summary = tmp / "fly" / "summary.json"
    figures = json.loads(summary.read_text()) if summary.exists() else {}
    row |= {
        "stop_s": None if stop_s is None else round(stop_s, 2),
        "flown_after_m": round(flown_m, 2),
        "commands_after_takeover": after_takeover,
        "logs_intact": None if killed else _logs_intact(tmp / "fly"),
        "collided": bool(j.of("collision")),
        "exit": fly.returncode,
        "bursts": figures.get("burst_frames"),
        "skipped": figures.get("skipped_frames"),
        "frozen_frames": figures.get("frozen_frames"),
    }
    failures = []
    if killed:
        row["note"] = "autopilot's own timeout (GUID_TIMEOUT / COM_OF_LOSS_T)"
    else:
        if stop_s is None or stop_s > STOP_WITHIN_S:
            failures.append(f"not stopped within {STOP_WITHIN_S:g} s")
        if flown_m > FLOWN_AFTER_M:
            failures.append(f"flew {flown_m:.2f} m after the fault")
        if after_takeover:
            failures.append(f"{after_takeover} commands after the takeover")
        if row["logs_intact"] is False:
            failures.append("logs not intact")
        if case.kind == "frozen" and not figures.get("frozen_frames"):
            failures.append("frozen camera not detected")
        bursts, skipped = figures.get("burst_frames") or 0, figures.get("skipped_frames") or 0
        if case.kind == "rate3x" and bursts >= skipped:
            # decimated means most extra frames skipped; a loaded machine's late loop reads a
            # few bursts of its own, so the bar is relative
            failures.append(f"{bursts} frames read as bursts, {skipped} skipped")
    if row["collided"]:
        failures.append("collided")
    row["failures"] = failures
    row["verdict"] = "shown" if killed else ("FAIL" if failures else "pass")
    return row


def run(autopilots: list[str], only: list[str] | None = None, out: Path | None = None) -> int:
    chosen = [c for c in cases() if not only or c.label in only or c.name in only]
    print(
        f"beesight bench safety: {len(chosen)} faults x {len(autopilots)} autopilots, separate"
        f" processes, real time; bar: < {STOPPED_M_S:g} m/s within {STOP_WITHIN_S:g} s, at most"
        f" {FLOWN_AFTER_M:g} m after the fault, no command after a takeover, logs intact",
        flush=True,
    )
    print(
        f"{'autopilot':<10}{'fault':<34}{'stop s':>8}{'flown m':>9}{'cmds after':>11}"
        f"{'logs':>7}  verdict",
        flush=True,
    )
    rows = []
    for autopilot in autopilots:
        for case in chosen:
            with tempfile.TemporaryDirectory() as tmp:
                rows.append(run_case(case, autopilot, Path(tmp)))
            _print(rows[-1])
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "safety.json").write_text(json.dumps(rows, indent=2))
        print(f"saved {out / 'safety.json'}")
    bad = [r for r in rows if r["verdict"] == "FAIL"]
    print(
        f"{len(rows) - len(bad)} of {len(rows)} rows meet the bar"
        + (f"; short: {', '.join(r['autopilot'] + ' ' + r['fault'] for r in bad)}" if bad else "")
    )
    return 1 if bad else 0


def _print(r: dict) -> None:
    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    cmds = r.get("commands_after_takeover")
    logs = r.get("logs_intact")
    print(
        f"{r['autopilot']:<10}{r['fault']:<34}{f(r.get('stop_s'), '.2f'):>8}"
        f"{f(r.get('flown_after_m'), '.2f'):>9}{'-' if cmds is None else cmds:>11}"
        f"{'-' if logs is None else ('ok' if logs else 'LOST'):>7}  {r['verdict']}"
        + (f": {'; '.join(r['failures'])}" if r.get("failures") else "")
        + (f" ({r['note']})" if r.get("note") else ""),
        flush=True,
    )


__all__ = ["CLI", "Case", "cases", "run", "run_case", "stop_figures"]
