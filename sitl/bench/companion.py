"""``beesight bench companion``: frame-to-setpoint latency and CPU per frame in the
multi-process SITL set-up (SITL with its MJPEG camera in one process, the companion in
another, MAVLink over loopback UDP), real time."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from beesight.sitl.flights.processes import run_processes
from beesight.sitl.flights.sim import configure


def run(world: str = "straight_corridor", seconds: float = 20.0) -> dict:
    cfg = configure(None, world, None, None, None)
    with tempfile.TemporaryDirectory() as tmp:
        out, metrics = run_processes(cfg, Path(tmp) / "run", seconds)
        summary = json.loads((out / "fly" / "summary.json").read_text())
    result = {
        "frames": summary["frames"],
        "latency_ms_median": summary["latency_ms_median"],
        "latency_ms_p99": summary["latency_ms_p99"],
        "process_ms_median": summary["process_ms_median"],
        "cpu_ms_per_frame": summary["cpu_ms_per_frame"],
        "rss_mb_peak": summary["rss_mb_peak"],
        "collided": metrics["collided"],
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
        f"threads: MJPEG decoding, vision, control, MAVLink)"
    )
    print(f"  companion peak RSS         {result['rss_mb_peak']:.0f} MB")
    return result
