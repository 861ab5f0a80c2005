"""Per-flight logs: the per-frame CSV and the process's memory."""

from __future__ import annotations

import csv
import dataclasses
import os
from pathlib import Path

from beesight.control.types import FrontalEvidence

FLOW_COLUMNS = ("left", "middle", "right", "conf_left", "conf_middle", "conf_right")
# the autopilot's local position (m), velocity (m/s) and heading (rad) at the frame
VEHICLE_COLUMNS = ("north_m", "east_m", "down_m", "vn_m_s", "ve_m_s", "vd_m_s", "yaw_rad")
DECISION_COLUMNS = ("angle", "speed", "guard", "forward_m_s", "right_m_s", "down_m_s")
# what the frontal stage decided from (control.types.FrontalEvidence), after its phase
FRONTAL_COLUMNS = tuple(f.name for f in dataclasses.fields(FrontalEvidence))
FRAME_COLUMNS = (
    "time_s",
    "frame",
    "capture_s",
    *FLOW_COLUMNS,
    *DECISION_COLUMNS,
    "mode",
    "reason",
    "latency_ms",
    *VEHICLE_COLUMNS,
    "phase",
    *FRONTAL_COLUMNS,
)
# wall-clock compute per frame: apart from frames.csv, which in the lockstep SITL is a pure
# function of the seed and config (a machine's timing is not)
TIMING_COLUMNS = ("frame", "process_ms")


def flow_columns(rf) -> dict:
    """The L/M/R scaled flow and confidences of a RegionFlow, as log columns."""
    if rf is None:
        return {}
    return {
        "left": rf.left.scaled,
        "middle": rf.middle.scaled,
        "right": rf.right.scaled,
        "conf_left": rf.left.confidence,
        "conf_middle": rf.middle.confidence,
        "conf_right": rf.right.confidence,
    }


def decision_columns(decision, setpoint) -> dict:
    """The fuzzy outputs and guard of a ControlDecision and a setpoint (None: none sent), as
    log columns."""
    out = {"guard": decision.guard.value}
    if decision.fuzzy is not None:
        out |= {"angle": decision.fuzzy.angle, "speed": decision.fuzzy.speed}
    if setpoint is not None:
        out |= {
            "forward_m_s": setpoint.forward_m_s,
            "right_m_s": setpoint.right_m_s,
            "down_m_s": setpoint.down_m_s,
        }
    return out


def cells(values: dict, columns: tuple[str, ...]) -> list[str]:
    """One CSV row: floats to 4 decimals, missing columns empty."""
    return [_fmt(values.get(c, "")) for c in columns]


class FrameLog:
    def __init__(
        self, path: Path, columns: tuple[str, ...] = FRAME_COLUMNS, append: bool = False
    ) -> None:
        """``append``: go on with an existing file (its header is kept), else start it."""
        path.parent.mkdir(parents=True, exist_ok=True)
        go_on = append and path.is_file() and path.stat().st_size > 0
        self._fh = open(path, "a" if go_on else "w", newline="")  # noqa: SIM115 - close()
        self._w = csv.writer(self._fh)
        self.columns = columns
        if not go_on:
            self._w.writerow(columns)
        self.path = path

    def row(self, values: dict) -> None:
        self._w.writerow(cells(values, self.columns))

    def close(self) -> None:
        self._fh.close()


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4f}"
    return str(v)


def rss_mb() -> float:
    """Resident set size of this process, MB (Linux /proc)."""
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 1e6
    except (OSError, ValueError):
        return float("nan")


def frame_row(event) -> dict:
    """The frames.csv row of one :class:`~beesight.companion.loop.avoidance.FrameEvent`."""
    return {
        "time_s": event.sent_s,
        "frame": event.index,
        "capture_s": event.capture_s,
        "mode": event.mode,
        "reason": event.reason.value,
        "latency_ms": "" if event.latency_ms is None else event.latency_ms,
        "phase": event.phase,
        **decision_columns(event.decision, event.setpoint),
        **flow_columns(event.region_flow),
        **vehicle_columns(event),
        **frontal_columns(event.frontal),
    }


def frontal_columns(evidence: FrontalEvidence | None) -> dict:
    """What the frontal stage decided from (None: no stage), as log columns."""
    if evidence is None:
        return {}
    return {c: getattr(evidence, c) for c in FRONTAL_COLUMNS}


def vehicle_columns(event) -> dict:
    """The autopilot's position, velocity and heading at the frame (none without a fix)."""
    if event.position_ned_m is None or event.velocity_ned_m_s is None:
        return {}
    values = (*event.position_ned_m, *event.velocity_ned_m_s, event.yaw_rad)
    return dict(zip(VEHICLE_COLUMNS, (float(v) for v in values), strict=True))


class VideoRecorder:
    """The camera's frames as a video (MJPG AVI at the camera rate), for ``beesight replay``;
    opened at the first frame, whose size it takes."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path, self.fps = path, fps
        self._writer = None

    def write(self, image) -> None:
        import cv2

        if self._writer is None:
            h, w = image.shape[:2]
            fourcc = cv2.VideoWriter_fourcc(*"MJPG")
            self._writer = cv2.VideoWriter(str(self.path), fourcc, self.fps, (w, h))
        self._writer.write(image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
