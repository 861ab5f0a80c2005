"""``beesight bench companion``: frame-to-setpoint latency and CPU per frame in the
multi-process SITL set-up (SITL with its MJPEG camera in one process, the companion in
another, MAVLink over loopback UDP), real time; with the telemetry off, writing flight.mcap,
and writing it with a Foxglove viewer attached to ``fly --live``, side by side in one run."""

from __future__ import annotations

import dataclasses
import json
import tempfile
import threading
from pathlib import Path

from beesight.sitl.bench.foxglove_client import watch
from beesight.sitl.flights.ports import free_port
from beesight.sitl.flights.processes import run_processes
from beesight.sitl.flights.sim import configure

VARIANTS = ("logs off", "flight.mcap", "mcap + live viewer")
ROWS = (
    ("frames", "frames", "{:.0f}"),
    ("latency_ms_median", "frame -> setpoint median (ms)", "{:.2f}"),
    ("latency_ms_p99", "frame -> setpoint p99 (ms)", "{:.2f}"),
    ("process_ms_median", "vision + control median (ms)", "{:.2f}"),
    ("logs_ms_per_frame", "logs and viewers per frame (ms)", "{:.2f}"),
    ("cpu_ms_per_frame", "companion CPU per frame (ms)", "{:.2f}"),
    ("rss_mb_peak", "companion peak RSS (MB)", "{:.0f}"),
    ("viewer_images_per_s", "viewer: images per s", "{:.1f}"),
    ("viewer_kb_per_s", "viewer: link kB per s", "{:.0f}"),
)


def _one(world: str, seconds: float, variant: str) -> dict:
    cfg = configure(None, world, None, None, None)
    if variant == "logs off":
        cfg = dataclasses.replace(cfg, companion=dataclasses.replace(cfg.companion, mcap_log=False))
    viewer: dict = {}
    fly_args: tuple[str, ...] = ()
    thread = None
    if variant == "mcap + live viewer":
        port = free_port()
        fly_args = ("--live", f"127.0.0.1:{port}")
        thread = threading.Thread(
            target=lambda: viewer.update(watch(f"ws://127.0.0.1:{port}")), daemon=True
        )
        thread.start()
    with tempfile.TemporaryDirectory() as tmp:
        out, metrics = run_processes(cfg, Path(tmp) / "run", seconds, fly_args)
        summary = json.loads((out / "fly" / "summary.json").read_text())
    if thread is not None:
        thread.join(timeout=10)
    result = {k: summary.get(k) for k, _, _ in ROWS[:7]} | {"collided": metrics["collided"]}
    if viewer:
        s = max(viewer["seconds"], 1e-6)
        result |= {"viewer_images_per_s": viewer["images"] / s}
        result |= {"viewer_kb_per_s": viewer["bytes"] / s / 1e3}
    return result


def run(world: str = "straight_corridor", seconds: float = 20.0) -> dict:
    print(
        f"beesight bench companion: {world}, {seconds:g} s of avoidance per column, companion"
        f" and SITL in separate processes (MAVLink over loopback UDP, camera over MJPEG/HTTP)"
    )
    results = {v: _one(world, seconds, v) for v in VARIANTS}
    print(f"  {'':34}" + "".join(f"{v:>20}" for v in VARIANTS))
    for key, label, fmt in ROWS:
        cells = []
        for v in VARIANTS:
            value = results[v].get(key)
            cells.append(f"{'-' if value is None else fmt.format(value):>20}")
        print(f"  {label:34}" + "".join(cells))
    print(
        "  (CPU: all the companion's threads, MJPEG decoding, vision, control, MAVLink and"
        " the logs; logs: frames.csv, map.npz, and flight.mcap / the live server where on)"
    )
    return results
