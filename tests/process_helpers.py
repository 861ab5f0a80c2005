"""Starting the SITL and the companion as separate processes, on free loopback ports."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from beesight.companion.mavlink.dialect import mavutil
from beesight.sitl.flights.ports import free_port


def beesight(*args, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "beesight.companion.cli", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        **kw,
    )


class Sitl:
    def __init__(self, tmp: Path, world="straight_corridor", camera=True):
        self.udp = free_port()
        self.tcp = free_port(socket.SOCK_STREAM)
        self.camera_port = free_port(socket.SOCK_STREAM) if camera else -1
        self.out = tmp / "sitl"
        self.proc = beesight(
            "sitl",
            "--world",
            world,
            "--udp",
            f"udpin:127.0.0.1:{self.udp}",
            "--tcp",
            f"tcpin:127.0.0.1:{self.tcp}",
            "--camera-port",
            str(self.camera_port),
            "--out",
            str(self.out),
        )
        line = self.proc.stdout.readline()
        assert "beesight sitl:" in line, line

    @property
    def camera_url(self):
        return f"http://127.0.0.1:{self.camera_port}/stream.mjpg"

    def stop(self) -> dict:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            self.proc.wait(timeout=20)
        return json.loads((self.out / "sitl_summary.json").read_text())


def fly(sitl: Sitl, tmp: Path, *extra, camera=None) -> tuple[subprocess.Popen, Path]:
    log_dir = tmp / "fly"
    proc = beesight(
        "fly",
        "--connect",
        f"udpout:127.0.0.1:{sitl.udp}",
        "--camera",
        camera or sitl.camera_url,
        "--log-dir",
        str(log_dir),
        *extra,
    )
    return proc, log_dir


def wait_for_line(proc: subprocess.Popen, text: str, timeout_s: float = 60.0) -> list[str]:
    lines = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"{text!r} not seen; output:\n{''.join(lines[-30:])}")


def read_tlog(path: Path):
    """(unix time, message) of every message in a .tlog."""
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (m := log.recv_match()) is not None:
        out.append((m._timestamp, m))
    return out


def pipe_bytes(a: socket.socket, b: socket.socket) -> None:
    """Copy a to b until either closes, then close both (a TCP relay's one direction)."""
    try:
        while data := a.recv(65536):
            b.sendall(data)
    except OSError:
        pass
    for s in (a, b):
        s.close()
