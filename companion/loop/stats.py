"""The avoidance loop's own figures: per-frame times and counts while it runs, and the
summary it writes (``summary.json`` in the run folder) when it ends."""

from __future__ import annotations

import dataclasses
import json
import statistics
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from beesight.companion.loop.flight_log import rss_mb

STATS_FRAMES = 10_000
"""Per-frame figures kept: a long flight's statistics cover its newest frames."""


def p99(values) -> float | None:
    """The 99th percentile (nearest rank) of ``values``; None when there are none."""
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]


@dataclass(frozen=True)
class LoopSummary:
    """What ``summary.json`` holds: how the loop ended and its figures."""

    exit_reason: str | None
    frames: int
    bad_frames: int
    burst_frames: int
    setpoints_sent: int
    latency_ms_median: float | None
    latency_ms_p99: float | None
    process_ms_median: float | None
    process_ms_p99: float | None
    rss_mb_peak: float
    cpu_ms_per_frame: float | None
    link: dict[str, Any]  # the link's figures (MavlinkLink.figures)
    skipped_frames: int = 0  # the source ran faster than [camera] fps: frames not processed
    frozen_frames: int = 0  # frames refused while the camera read as frozen
    stop: str | None = None  # why the stop path ran, and what it did (None: it did not)
    logs_ms_per_frame: float | None = None  # the logs' and viewers' wall time, after the send

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def write(self, path: Path) -> None:
        path.write_text(json.dumps(self.as_dict(), indent=2))

    @classmethod
    def read(cls, path: Path) -> LoopSummary:
        """A ``summary.json`` as written (keys beyond the summary's, added by the lockstep
        flight, are left out)."""
        table = json.loads(path.read_text())
        return cls(**{f.name: table.get(f.name, f.default) for f in dataclasses.fields(cls)})


@dataclass
class FrameStages:
    """Wall seconds the loop's frames spent per stage, summed (``beesight bench sitl``)."""

    link_s: float = 0.0  # reading and decoding the telemetry of the frame's interval
    vision_s: float = 0.0  # the vision pipeline, the frozen-camera check
    control_s: float = 0.0  # the frontal stage and the fuzzy controller
    logs_s: float = 0.0  # after the setpoint: frames.csv, map.npz, flight.mcap, a live viewer

    def lap(self, stage: str, since_s: float) -> float:
        """Add the wall time since ``since_s`` (perf_counter) to ``stage``; returns now."""
        now = time.perf_counter()
        setattr(self, stage, getattr(self, stage) + now - since_s)
        return now


@dataclass
class LoopStats:
    """Counts and bounded per-frame times, kept while the loop runs."""

    latencies_ms: deque = field(default_factory=lambda: deque(maxlen=STATS_FRAMES))
    process_ms: deque = field(default_factory=lambda: deque(maxlen=STATS_FRAMES))
    frames: int = 0
    bad_frames: int = 0
    burst_frames: int = 0
    skipped_frames: int = 0
    frozen_frames: int = 0
    stages: FrameStages = field(default_factory=FrameStages)
    peak_rss_mb: float = field(default_factory=rss_mb)
    cpu0_s: float | None = None  # process time when the loop started running

    def sample_memory(self) -> None:
        self.peak_rss_mb = max(self.peak_rss_mb, rss_mb())

    def status_line(self, state, reason: str, sp) -> str:
        """The console line a running loop prints every ``status_interval_s``."""
        lat = self.latencies_ms[-1] if self.latencies_ms else float("nan")
        return (
            f"[beesight] {state.mode:<8} {'ARMED' if state.armed else 'disarmed':<8} "
            f"{reason:<15} frames {self.frames:>5} "
            f"fwd {sp.forward_m_s if sp else 0:+.2f} right {sp.right_m_s if sp else 0:+.2f}"
            f" m/s  latency {lat:5.1f} ms  rss {self.peak_rss_mb:.0f} MB"
        )

    def summary(
        self, exit_reason: str | None, setpoints_sent: int, link: dict[str, Any]
    ) -> LoopSummary:
        lat, proc = self.latencies_ms, self.process_ms
        cpu = None
        if self.frames and self.cpu0_s is not None:
            cpu = 1e3 * (time.process_time() - self.cpu0_s) / self.frames
        return LoopSummary(
            exit_reason=exit_reason,
            frames=self.frames,
            bad_frames=self.bad_frames,
            burst_frames=self.burst_frames,
            setpoints_sent=setpoints_sent,
            latency_ms_median=statistics.median(lat) if lat else None,
            latency_ms_p99=p99(lat),
            process_ms_median=statistics.median(proc) if proc else None,
            process_ms_p99=p99(proc),
            rss_mb_peak=round(self.peak_rss_mb, 1),
            cpu_ms_per_frame=cpu,
            link=link,
            skipped_frames=self.skipped_frames,
            frozen_frames=self.frozen_frames,
            logs_ms_per_frame=1e3 * self.stages.logs_s / self.frames if self.frames else None,
        )
