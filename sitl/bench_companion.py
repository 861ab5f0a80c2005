"""``beesight bench companion``: frame-to-setpoint latency and CPU per frame in the
multi-process SITL set-up (SITL with its MJPEG camera in one process, the companion in
another, MAVLink over loopback UDP), real time."""

from __future__ import annotations

import json
import os
import resource
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

from sitl.ports import free_port


def run(world: str = "straight_corridor", seconds: float = 20.0) -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    udp, cam = free_port(), free_port(socket.SOCK_STREAM)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sitl = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "companion.cli",
                "sitl",
                "--world",
                world,
                "--udp",
                f"udpin:127.0.0.1:{udp}",
                "--tcp",
                "",
                "--camera-port",
                str(cam),
                "--out",
                str(tmp / "sitl"),
            ],
            env=env,
            stdout=subprocess.PIPE,
            text=True,
        )
        sitl.stdout.readline()
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        fly = subprocess.run(
            [
                sys.executable,
                "-m",
                "companion.cli",
                "fly",
                "--connect",
                f"udpout:127.0.0.1:{udp}",
                "--camera",
                f"http://127.0.0.1:{cam}/stream.mjpg",
                "--takeoff",
                "1.5",
                "--duration",
                str(seconds),
                "--log-dir",
                str(tmp / "fly"),
            ],
            env=env,
            capture_output=True,
            text=True,
            timeout=seconds + 120,
        )
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        sitl.send_signal(2)
        sitl.wait(timeout=30)
        if fly.returncode != 0:
            raise RuntimeError(f"companion failed:\n{fly.stdout}\n{fly.stderr}")
        summary = json.loads((tmp / "fly" / "summary.json").read_text())
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    result = {
        "frames": summary["frames"],
        "latency_ms_median": summary["latency_ms_median"],
        "latency_ms_p99": summary["latency_ms_p99"],
        "process_ms_median": summary["process_ms_median"],
        "cpu_ms_per_frame": summary["cpu_ms_per_frame"],
        "cpu_ms_per_frame_with_startup": 1e3 * cpu_s / max(1, summary["frames"]),
        "rss_mb_peak": summary["rss_mb_peak"],
    }
    print(
        f"beesight bench companion: {world}, {seconds:g} s of avoidance, companion and SITL "
        f"in separate processes (MAVLink over loopback UDP, camera over MJPEG/HTTP)"
    )
    print(f"  frames                     {result['frames']}")
    print(
        f"  frame -> setpoint latency  median {result['latency_ms_median']:.2f} ms, "
        f"p99 {result['latency_ms_p99']:.2f} ms"
    )
    print(f"  vision + control per frame median {result['process_ms_median']:.2f} ms")
    print(
        f"  companion CPU per frame    {result['cpu_ms_per_frame']:.2f} ms while flying (all "
        f"threads: MJPEG decoding, vision, control, MAVLink); "
        f"{result['cpu_ms_per_frame_with_startup']:.2f} ms with start-up"
    )
    print(f"  companion peak RSS         {result['rss_mb_peak']:.0f} MB")
    return result
