"""``beesight bench faults``: each fault, in a few worlds, with the SITL and the companion as
separate processes and the fault injected by a real proxy between them.

Per cell: collided, max speed while degraded, time from the fault to the companion's safe
state, and whether it recovered (re-engaged) after a transient fault.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import signal
import socket
import subprocess
import tempfile
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from companion.mavlink import mavlink
from sitl.faults import CameraFaultProxy, CameraFaults, LinkFaults, UdpFaultProxy
from sitl.ports import free_port
from sitl.processes import fly_command, sitl_command

FAULT_AT_S = 9.0  # after the proxies start: the vehicle is up and avoiding by then
FAULT_FOR_S = 3.0


@dataclass(frozen=True)
class Fault:
    name: str
    link: LinkFaults | None = None
    camera: CameraFaults | None = None
    transient: bool = True


FAULTS = (
    Fault("none"),
    Fault("packet_loss_30", link=LinkFaults(loss=0.3)),
    Fault("latency_200ms", link=LinkFaults(latency_s=0.2, jitter_s=0.05)),
    Fault("dup_reorder", link=LinkFaults(duplicate=0.2, reorder=0.2, jitter_s=0.03)),
    Fault("link_outage_4s", link=LinkFaults(outage_start_s=FAULT_AT_S, outage_s=4.0)),
    Fault("frame_drops_30", camera=CameraFaults(drop=0.3)),
    Fault("camera_freeze_1s", camera=CameraFaults(freeze_start_s=FAULT_AT_S, freeze_s=1.0)),
    Fault(
        "camera_freeze_3s",
        camera=CameraFaults(freeze_start_s=FAULT_AT_S, freeze_s=FAULT_FOR_S),
        transient=False,  # longer than camera_lost_s: hands over to BRAKE
    ),
    Fault("black_frames_3s", camera=CameraFaults(black_start_s=FAULT_AT_S, black_s=FAULT_FOR_S)),
    Fault("noise_burst_3s", camera=CameraFaults(noise_start_s=FAULT_AT_S, noise_s=FAULT_FOR_S)),
    Fault("camera_disconnect", camera=CameraFaults(disconnect_at_s=FAULT_AT_S), transient=False),
    Fault("autopilot_restart", transient=False),  # SIGKILL, reboot: disarmed on ground
)
DEGRADED = ("stale_frame", "link_degraded", "link_lost", "camera_lost")
_STATE = re.compile(r"^(\S+ \S+) \S+ beesight.companion: state (\S+) -> (\S+)")


def _transitions(log_path: Path) -> list[tuple[float, str, str]]:
    out = []
    for line in log_path.read_text().splitlines():
        m = _STATE.match(line)
        if m:
            t = datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f").timestamp()
            out.append((t, m.group(2), m.group(3)))
    return out


def _commands_after_restart(tlog: Path, trans, fault_t: float, rebooted: dict) -> int:
    """Setpoints the companion must not have sent across an autopilot restart: any moving
    one that reached the rebooted autopilot (its own count), and any at all sent once the
    companion had heard it (disarmed). Zero-velocity stops that reach it before that (the
    stale-frame and late-heartbeat holds, which cannot know of a reboot) are ignored by a
    disarmed ArduCopter and allowed."""
    from companion.mavlink import mavutil

    heard = next((t for t, _, new in trans if new == "not_armed" and t > fault_t), math.inf)
    late = 0
    log = mavutil.mavlink_connection(str(tlog))
    while (m := log.recv_match(type="SET_POSITION_TARGET_LOCAL_NED")) is not None:
        late += m.get_srcComponent() == 191 and m._timestamp > heard
    return late + rebooted["autopilot"].get("rx_moving_setpoint", 0)


def run_cell(fault: Fault, world: str, duration_s: float, tmp: Path) -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    udp, cam = free_port(), free_port(socket.SOCK_STREAM)
    sitl = subprocess.Popen(
        sitl_command(world, udp, cam, tmp / "sitl"), env=env, stdout=subprocess.PIPE, text=True
    )
    link_proxy = cam_proxy = None
    try:
        sitl.stdout.readline()
        import time

        started = time.time()
        started_mono = time.monotonic()
        connect, camera = f"udpout:127.0.0.1:{udp}", f"http://127.0.0.1:{cam}/stream.mjpg"
        if fault.link is not None:
            link_proxy = UdpFaultProxy(("127.0.0.1", udp), fault.link, seed=1)
            connect = f"udpout:127.0.0.1:{link_proxy.port}"
        if fault.camera is not None:
            cam_proxy = CameraFaultProxy(camera, fault.camera, seed=2)
            camera = cam_proxy.url
        fly_cmd = fly_command(connect, camera, tmp / "fly", duration_s)
        restarted = None
        if fault.name == "autopilot_restart":
            fly_proc = subprocess.Popen(
                fly_cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
            )
            time.sleep(max(0.0, started + FAULT_AT_S - time.time()))
            sitl.kill()  # the autopilot dies mid-flight ...
            sitl.wait()
            sitl = subprocess.Popen(
                sitl_command(world, udp, cam, tmp / "sitl2"),
                env=env,
                stdout=subprocess.PIPE,
                text=True,
            )  # ... and boots again
            sitl.stdout.readline()
            restarted = tmp / "sitl2"
            out, _ = fly_proc.communicate(timeout=duration_s + 120)
            fly = subprocess.CompletedProcess(fly_cmd, fly_proc.returncode, out, "")
        else:
            fly = subprocess.run(
                fly_cmd, env=env, capture_output=True, text=True, timeout=duration_s + 120
            )
    finally:
        for p in (link_proxy, cam_proxy):
            if p is not None:
                p.close()
        sitl.send_signal(signal.SIGINT)
        sitl.wait(timeout=30)
    first = tmp / "sitl" / "sitl_summary.json"  # absent when the autopilot was killed
    summary = (
        json.loads(first.read_text())
        if first.exists()
        else {"collisions": [], "min_clearance_m": None}
    )
    after_restart = None
    rates_after_restart: dict = {}
    if restarted is not None:
        second = json.loads((restarted / "sitl_summary.json").read_text())
        summary["collisions"] = summary["collisions"] + second["collisions"]
        rates_after_restart = second.get("message_rates_hz", {})
        rebooted = second
    traj = []
    if (tmp / "sitl" / "trajectory.csv").exists():
        with open(tmp / "sitl" / "trajectory.csv") as fh:
            traj = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    log = tmp / "fly" / "companion.log"
    trans = _transitions(log) if log.exists() else []
    fault_t = started + FAULT_AT_S
    if restarted is not None:
        after_restart = _commands_after_restart(
            tmp / "fly" / "companion.tlog", trans, fault_t, rebooted
        )
    window = {"link_outage_4s": 4.0, "camera_freeze_1s": 1.0}.get(fault.name, FAULT_FOR_S)
    # the failsafe's states (companion.log, wall clock) ...
    safe = next(
        (t - fault_t for t, _, new in trans if new in DEGRADED and t >= fault_t - 0.5), None
    )
    recovered = any(new == "engaged" and t > fault_t + window for t, _, new in trans)
    # ... and the control stage's low-confidence guard (frames.csv, monotonic clock)
    fault_m = started_mono + FAULT_AT_S
    frames_csv = tmp / "fly" / "frames.csv"
    rows = []
    if frames_csv.exists():
        with open(frames_csv) as fh:
            rows = list(csv.DictReader(fh))
    guarded = [
        float(r["time_s"]) - fault_m
        for r in rows
        if r["guard"].startswith("blind") and float(r["time_s"]) >= fault_m - 0.5
    ]
    if guarded and (safe is None or guarded[0] < safe):
        safe = guarded[0]
        recovered = recovered or any(
            r["guard"] == "normal" and float(r["time_s"]) > fault_m + window for r in rows
        )
    # simulated time runs with the wall clock here (x1): index the trajectory by it
    t0_sim = traj[0]["t_s"] if traj else 0.0
    degraded_speeds = [
        (r["vn_m_s"] ** 2 + r["ve_m_s"] ** 2) ** 0.5
        for r in traj
        if FAULT_AT_S <= r["t_s"] - t0_sim <= FAULT_AT_S + 5.0
    ]
    return {
        "fault": fault.name,
        "world": world,
        "collided": bool(summary["collisions"]),
        "min_clearance_m": summary["min_clearance_m"],
        "max_speed_degraded_m_s": round(max(degraded_speeds), 3) if degraded_speeds else None,
        "time_to_safe_s": round(safe, 2) if safe is not None else None,
        "recovered": recovered if fault.transient else None,
        "exit": "ok" if fly.returncode == 0 else f"rc {fly.returncode}",
        "setpoints_after_restart": after_restart,
        # the companion asked the rebooted autopilot for its streams again
        "attitude_hz_after_restart": rates_after_restart.get(str(mavlink.MAVLINK_MSG_ID_ATTITUDE)),
    }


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
        f"{'to safe s':>10}{'recovered':>10}"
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
                f"{'-' if r['recovered'] is None else str(r['recovered']):>10}",
                flush=True,
            )
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "faults.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        print(f"saved {out / 'faults.csv'}")
    return rows
