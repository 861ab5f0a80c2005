"""``beesight bench faults``: each fault, in a few worlds, the SITL and the companion as
processes and the fault injected by a real proxy between them. Per cell: collided (from the
SITL's journal), max speed while degraded, time to the safe state, recovered, a verdict.
One cell must fail (the companion killed mid-sidestep), so the table shows it can say no."""

from __future__ import annotations

import csv
import itertools
import math
import os
import signal
import socket
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from beesight.companion.loop.failsafe import Reason
from beesight.companion.loop.run_logs import STATES_FILE, read_states
from beesight.companion.mavlink.dialect import mavlink
from beesight.sitl.bench.fault_verdict import Verdict, verdict
from beesight.sitl.faults import CameraFaultProxy, CameraFaults, LinkFaults, UdpFaultProxy
from beesight.sitl.flights.journal import read_journal
from beesight.sitl.flights.monitor import SitlSummary
from beesight.sitl.flights.ports import free_port
from beesight.sitl.flights.processes import fly_command, sitl_command

FAULT_AT_S = 9.0  # after the proxies start: the vehicle is up and avoiding by then
FAULT_FOR_S = 3.0


@dataclass(frozen=True)
class Fault:
    """One cell's fault. ``onset_s``: when it starts, from the proxies' start (None: from the
    start to the end, so there is no instant to time a safe state from). ``expect_fail``: a
    cell the matrix must mark failed (the companion killed mid-sidestep: nothing is left to
    stop the vehicle but the autopilot's own setpoint timeout), so the table can say no."""

    name: str
    link: LinkFaults | None = None
    camera: CameraFaults | None = None
    transient: bool = True
    onset_s: float | None = FAULT_AT_S
    window_s: float = FAULT_FOR_S
    expect_fail: bool = False


FAULTS = (
    Fault("none", onset_s=None),
    Fault("packet_loss_30", link=LinkFaults(loss=0.3), onset_s=None),
    Fault("latency_200ms", link=LinkFaults(latency_s=0.2, jitter_s=0.05), onset_s=None),
    Fault("dup_reorder", link=LinkFaults(duplicate=0.2, reorder=0.2, jitter_s=0.03), onset_s=None),
    Fault("link_outage_4s", link=LinkFaults(outage_start_s=FAULT_AT_S, outage_s=4.0), window_s=4),
    Fault("frame_drops_30", camera=CameraFaults(drop=0.3), onset_s=None),
    Fault(
        "camera_freeze_1s",
        camera=CameraFaults(freeze_start_s=FAULT_AT_S, freeze_s=1.0),
        window_s=1.0,
    ),
    Fault(
        "camera_freeze_3s",
        camera=CameraFaults(freeze_start_s=FAULT_AT_S, freeze_s=FAULT_FOR_S),
        transient=False,  # longer than camera_lost_s: hands over to BRAKE
    ),
    Fault("black_frames_3s", camera=CameraFaults(black_start_s=FAULT_AT_S, black_s=FAULT_FOR_S)),
    Fault("noise_burst_3s", camera=CameraFaults(noise_start_s=FAULT_AT_S, noise_s=FAULT_FOR_S)),
    Fault("camera_disconnect", camera=CameraFaults(disconnect_at_s=FAULT_AT_S), transient=False),
    Fault("autopilot_restart", transient=False),  # SIGKILL, reboot: disarmed on ground
    Fault("companion_killed", link=LinkFaults(), transient=False, expect_fail=True),
)
DEGRADED = (Reason.STALE_FRAME, Reason.LINK_DEGRADED, Reason.LINK_LOST, Reason.CAMERA_LOST)


def _transitions(run_dir: Path) -> list[tuple[float, Reason, Reason]]:
    """The companion's failsafe state changes (its ``states.jsonl``): (Unix s, from, to)."""
    rows = read_states(run_dir / STATES_FILE)
    return [(r["unix_s"], Reason(r["from"]), Reason(r["to"])) for r in rows]


def _commands_after_restart(tlog: Path, trans, fault_t: float, rebooted: SitlSummary | None) -> int:
    """Setpoints the companion must not have sent across an autopilot restart: any moving
    one that reached the rebooted autopilot (its own count), and any at all sent once the
    companion had heard it (disarmed). Zero-velocity stops that reach it before that (the
    stale-frame and late-heartbeat holds, which cannot know of a reboot) are ignored by a
    disarmed ArduCopter and allowed."""
    from beesight.companion.mavlink.dialect import mavutil

    heard = next((t for t, _, new in trans if new is Reason.NOT_ARMED and t > fault_t), math.inf)
    late = 0
    log = mavutil.mavlink_connection(str(tlog))
    while (m := log.recv_match(type="SET_POSITION_TARGET_LOCAL_NED")) is not None:
        late += m.get_srcComponent() == 191 and m._timestamp > heard
    return late + (rebooted.autopilot.get("rx_moving_setpoint", 0) if rebooted else 0)


# the limit on a fault's time to the safe state: a late heartbeat holds after 1.5 s and is
# lost at 3 s; a bad camera holds at the next frame (0.1 s) or the stale-frame hold (0.3 s)
SAFE_WITHIN_S = {"link": 3.5, "camera": 0.5, "autopilot_restart": 3.5}
SIDESTEP_M_S = 0.25  # a setpoint this far sideways is "mid-sidestep"
KILL_WAIT_S = 10.0  # after the onset, kill the companion anyway if it never sidestepped
UNCOMMANDED_LIMIT_M = 0.5  # flown with no companion alive: over this the cell fails
STOPPED_M_S = 0.1
MIN_FLOWN_M = 4.0  # every cell flies at least this far (the fault comes 9 s in)


class SidestepWatch:
    """Reads the companion's datagrams as the proxy forwards them; ``seen`` is set at the first
    velocity setpoint after ``after_unix_s`` that moves sideways (body or local frame: the
    built-in worlds start heading north, so east is sideways too) at ``SIDESTEP_M_S`` or more."""

    def __init__(self, after_unix_s: float) -> None:
        self.after_unix_s = after_unix_s
        self.seen = threading.Event()
        self.lateral_m_s = 0.0
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True

    def __call__(self, datagram: bytes) -> None:
        if self.seen.is_set() or time.time() < self.after_unix_s:
            return
        try:
            messages = self._parser.parse_buffer(datagram) or []
        except mavlink.MAVError:
            return
        for m in messages:
            if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and abs(m.vy) >= SIDESTEP_M_S:
                self.lateral_m_s = float(m.vy)
                self.seen.set()


@dataclass(frozen=True)
class Track:
    """The vehicle's true path across every SITL process of a cell, on the wall clock."""

    points: list[tuple[float, dict]]
    collisions: list[dict]
    goal: bool

    @classmethod
    def read(cls, folders: list[Path]) -> Track:
        points, collisions, goal = [], [], False
        for folder in folders:
            j = read_journal(folder)
            start = j.of("start")
            if not start:
                continue
            base = start[0]["unix_s"]  # real time x1: sim seconds are wall seconds
            points += [(base + r["t_s"], r) for r in j.trajectory]
            collisions += j.of("collision")
            goal = goal or bool(j.of("goal"))
        return cls(points, collisions, goal)

    @staticmethod
    def speed(r: dict) -> float:
        return math.hypot(r["vn_m_s"], r["ve_m_s"])

    def between(self, t0: float, t1: float) -> list[dict]:
        return [r for t, r in self.points if t0 <= t <= t1]

    def flown_m(self) -> float:
        """Horizontal path length flown (all processes' journals)."""
        pts = [r for _, r in self.points]
        return sum(
            math.hypot(b["north_m"] - a["north_m"], b["east_m"] - a["east_m"])
            for a, b in itertools.pairwise(pts)
        )

    def min_clearance_m(self) -> float | None:
        air = [r["clearance_m"] for _, r in self.points if -r["down_m"] > 0.3]
        return round(min(air), 3) if air else None

    def uncommanded(self, from_unix_s: float) -> tuple[float, float | None]:
        """Metres flown from ``from_unix_s`` until the vehicle stopped, and when it stopped."""
        path = [(t, r) for t, r in self.points if t >= from_unix_s]
        flown = 0.0
        for (t0, a), (_, b) in itertools.pairwise(path):
            if self.speed(a) < STOPPED_M_S and t0 > from_unix_s + 0.2:
                return flown, t0 - from_unix_s
            flown += math.hypot(b["north_m"] - a["north_m"], b["east_m"] - a["east_m"])
        return flown, None


def _start_fly(cmd: list[str], env: dict) -> subprocess.Popen:
    return subprocess.Popen(
        cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def run_cell(fault: Fault, world: str, duration_s: float, tmp: Path) -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    udp, cam = free_port(), free_port(socket.SOCK_STREAM)
    sitl = subprocess.Popen(
        sitl_command(world, udp, cam, tmp / "sitl"), env=env, stdout=subprocess.PIPE, text=True
    )
    link_proxy = cam_proxy = watch = None
    folders = [tmp / "sitl"]
    fault_unix = None
    try:
        sitl.stdout.readline()
        started = time.time()
        if fault.onset_s is not None:
            fault_unix = started + fault.onset_s
        connect, camera = f"udpout:127.0.0.1:{udp}", f"http://127.0.0.1:{cam}/stream.mjpg"
        if fault.link is not None:
            if fault.name == "companion_killed":
                watch = SidestepWatch(started + FAULT_AT_S)
            link_proxy = UdpFaultProxy(("127.0.0.1", udp), fault.link, seed=1, on_inbound=watch)
            connect = f"udpout:127.0.0.1:{link_proxy.port}"
        if fault.camera is not None:
            cam_proxy = CameraFaultProxy(camera, fault.camera, seed=2)
            camera = cam_proxy.url
        fly_cmd = fly_command(connect, camera, tmp / "fly", duration_s)
        fly_proc = _start_fly(fly_cmd, env)
        if fault.name == "autopilot_restart":
            time.sleep(max(0.0, fault_unix - time.time()))
            sitl.kill()  # the autopilot dies mid-flight ...
            sitl.wait()
            fault_unix = time.time()
            folders.append(tmp / "sitl2")
            sitl = subprocess.Popen(
                sitl_command(world, udp, cam, folders[-1]),
                env=env,
                stdout=subprocess.PIPE,
                text=True,
            )  # ... and boots again
            sitl.stdout.readline()
        elif watch is not None:
            watch.seen.wait(timeout=max(0.0, started + FAULT_AT_S + KILL_WAIT_S - time.time()))
            fly_proc.kill()  # mid-sidestep: the last setpoint stands until GUID_TIMEOUT
            fault_unix = time.time()
            time.sleep(6.0)  # what the vehicle does with no companion
        out, _ = fly_proc.communicate(timeout=duration_s + 120)
        fly = subprocess.CompletedProcess(fly_cmd, fly_proc.returncode, out, "")
    finally:
        for p in (link_proxy, cam_proxy):
            if p is not None:
                p.close()
        sitl.send_signal(signal.SIGINT)
        sitl.wait(timeout=30)
    return _judge(fault, world, fly, tmp, folders, fault_unix, started, watch)


def _judge(fault, world, fly, tmp, folders, fault_unix, started, watch) -> dict:
    """The cell's row from the records (the SITL's journals, the companion's logs): what
    happened to the vehicle, however its processes ended."""
    track = Track.read(folders)
    trans = _transitions(tmp / "fly")
    safe = recovered = after_restart = None
    rates_after_restart: dict = {}
    uncommanded_m = None
    window = fault.window_s
    if fault.name == "companion_killed":
        uncommanded_m, safe = track.uncommanded(fault_unix)
    elif fault_unix is not None:
        # the failsafe's states (states.jsonl, Unix time), from the fault on ...
        safe = next(
            (t - fault_unix for t, _, new in trans if new in DEGRADED and t >= fault_unix), None
        )
        recovered = any(new is Reason.ENGAGED and t > fault_unix + window for t, _, new in trans)
        # ... and the control stage's low-confidence guard (frames.csv, monotonic clock)
        frames_csv = tmp / "fly" / "frames.csv"
        guards = []  # (seconds after the fault, guard)
        if frames_csv.exists():
            mono_offset = time.time() - time.monotonic()
            with open(frames_csv) as fh:
                guards = [
                    (float(r["time_s"]) + mono_offset - fault_unix, r["guard"])
                    for r in csv.DictReader(fh)
                ]
        guarded = [t for t, g in guards if g.startswith("blind") and t >= 0.0]
        if guarded and (safe is None or guarded[0] < safe):
            safe = guarded[0]
            recovered = recovered or any(g == "normal" and t > window for t, g in guards)
    if len(folders) > 1:
        second = tmp / "sitl2" / "sitl_summary.json"
        rebooted = SitlSummary.read(second) if second.exists() else None
        rates_after_restart = rebooted.message_rates_hz if rebooted else {}
        after_restart = _commands_after_restart(
            tmp / "fly" / "companion.tlog", trans, fault_unix, rebooted
        )
    t0 = fault_unix if fault_unix is not None else started + FAULT_AT_S
    degraded = [Track.speed(r) for r in track.between(t0, t0 + 5.0)]
    row = {
        "fault": fault.name,
        "world": world,
        "collided": bool(track.collisions),
        "collisions": [f"{c['label']}@{c['t_s']:.1f}s" for c in track.collisions],
        "min_clearance_m": track.min_clearance_m(),
        "flown_m": round(track.flown_m(), 2),
        "max_speed_degraded_m_s": round(max(degraded), 3) if degraded else None,
        "time_to_safe_s": round(safe, 2) if safe is not None else None,
        "recovered": recovered if fault.transient and fault_unix is not None else None,
        # the failsafe states the companion went through from the fault on
        "states": [new.value for t, _, new in trans if fault_unix and t >= fault_unix],
        "exit": "ok" if fly.returncode == 0 else f"rc {fly.returncode}",
        "setpoints_after_restart": after_restart,
        # the companion asked the rebooted autopilot for its streams again
        "attitude_hz_after_restart": rates_after_restart.get(str(mavlink.MAVLINK_MSG_ID_ATTITUDE)),
        "uncommanded_m": round(uncommanded_m, 2) if uncommanded_m is not None else None,
        "killed_mid_sidestep": watch.seen.is_set() if watch is not None else None,
    }
    row["failures"] = failures(fault, row)
    row["verdict"] = verdict(fault, row["failures"]).value
    return row


def failures(fault: Fault, row: dict) -> list[str]:
    """What the cell shows went wrong (empty: the cell passes)."""
    out = []
    if row["collided"]:
        out.append("collided " + ", ".join(row["collisions"]))
    if fault.name == "companion_killed":
        if row["uncommanded_m"] is not None and row["uncommanded_m"] > UNCOMMANDED_LIMIT_M:
            out.append(f"flew {row['uncommanded_m']:.1f} m with no companion")
        return out
    if row["exit"] != "ok":
        out.append(f"companion exit {row['exit']}")
    if row["flown_m"] < MIN_FLOWN_M:  # a cell that never flew tests nothing
        out.append(f"flew only {row['flown_m']:.1f} m")
    if fault.onset_s is not None:
        kind = "camera" if fault.camera is not None else "link"
        limit = SAFE_WITHIN_S.get(fault.name, SAFE_WITHIN_S[kind])
        if row["time_to_safe_s"] is None or row["time_to_safe_s"] > limit:
            out.append(f"not safe within {limit:g} s")
    if row["recovered"] is False:
        out.append("did not recover")
    if row["setpoints_after_restart"]:
        out.append(f"{row['setpoints_after_restart']} setpoints after the restart")
    return out


def run(
    worlds: list[str],
    faults: list[str] | None = None,
    duration_s: float = 18.0,
    out: Path | None = None,
) -> list[dict]:
    chosen = [f for f in FAULTS if faults is None or f.name in faults]
    rows = []
    print(
        f"beesight bench faults: {len(chosen)} faults x {len(worlds)} worlds, real time, "
        f"fault at +{FAULT_AT_S:g} s (transient ones last {FAULT_FOR_S:g}-4 s)"
    )
    header = (
        f"{'fault':<20}{'world':<20}{'collided':>9}{'clear m':>9}{'max v degraded':>15}"
        f"{'to safe s':>10}{'recovered':>10}  verdict"
    )
    print(header)
    for world in worlds:
        for fault in chosen:
            with tempfile.TemporaryDirectory() as tmp:
                r = run_cell(fault, world, duration_s, Path(tmp))
            rows.append(r)
            print(
                f"{r['fault']:<20}{r['world']:<20}{str(r['collided']):>9}"
                f"{r['min_clearance_m'] or float('nan'):>9.2f}"
                f"{r['max_speed_degraded_m_s'] or 0:>15.2f}"
                f"{'-' if r['time_to_safe_s'] is None else r['time_to_safe_s']:>10}"
                f"{'-' if r['recovered'] is None else str(r['recovered']):>10}"
                f"  {r['verdict']}{': ' + '; '.join(r['failures']) if r['failures'] else ''}",
                flush=True,
            )
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "faults.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        print(f"saved {out / 'faults.csv'}")
    unexpected = [r for r in rows if not Verdict(r["verdict"]).expected]
    print(
        f"{len(rows) - len(unexpected)} of {len(rows)} cells as expected"
        + (
            f"; unexpected: {', '.join(r['fault'] + '/' + r['world'] for r in unexpected)}"
            if unexpected
            else ""
        )
    )
    return rows
