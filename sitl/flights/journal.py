"""The SITL's flight record written as it happens, so that a run whose processes die (an
autopilot killed mid-flight by the fault matrix, a crash, a power cut) still says what
happened to the vehicle: ``trajectory.csv`` (true state every 0.1 s, flushed each second)
and ``events.jsonl`` (collisions, goal, take-overs, restarts; flushed at once), each line
with the simulated time and the wall clock."""

from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from beesight.companion.loop.run_logs import read_states

TRAJECTORY_COLUMNS = (
    "t_s",
    "north_m",
    "east_m",
    "down_m",
    "vn_m_s",
    "ve_m_s",
    "vd_m_s",
    "yaw_rad",
    "clearance_m",
)
FLUSH_EVERY = 10  # trajectory rows: a kill loses at most a second of it


EVENTS_FILE = "events.jsonl"


def trajectory_row(sample, t0_s: float = 0.0) -> list[str]:
    return [
        f"{sample.t_s - t0_s:.2f}",
        *(f"{v:.3f}" for v in sample.pos),
        *(f"{v:.3f}" for v in sample.vel),
        f"{sample.yaw:.4f}",
        f"{sample.clearance_m:.3f}",
    ]


class FlightJournal:
    """Appends to ``folder``/trajectory.csv and ``folder``/events.jsonl while the run goes."""

    def __init__(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.folder = folder
        self._traj = open(folder / "trajectory.csv", "w", newline="")  # noqa: SIM115
        self._rows = csv.writer(self._traj)
        self._rows.writerow(TRAJECTORY_COLUMNS)
        self._traj.flush()
        self._events = open(folder / EVENTS_FILE, "a")  # noqa: SIM115
        self._pending = 0

    def sample(self, sample) -> None:
        self._rows.writerow(trajectory_row(sample))
        self._pending += 1
        if self._pending >= FLUSH_EVERY:
            self._traj.flush()
            self._pending = 0

    def event(self, kind: str, t_s: float, **fields) -> None:
        line = {"event": kind, "t_s": round(t_s, 3), "unix_s": round(time.time(), 3), **fields}
        self._events.write(json.dumps(line) + "\n")
        self._events.flush()

    def close(self) -> None:
        for fh in (self._traj, self._events):
            if not fh.closed:
                fh.close()


@dataclass
class Journal:
    """What a journal folder says, however its run ended."""

    trajectory: list[dict] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)

    def of(self, kind: str) -> list[dict]:
        return [e for e in self.events if e["event"] == kind]


def read_journal(folder: Path) -> Journal:
    """The records of ``folder`` (a torn last line, as a kill leaves it, is skipped)."""
    j = Journal()
    traj = folder / "trajectory.csv"
    if traj.exists():
        with open(traj) as fh:
            for row in csv.DictReader(fh):
                try:
                    j.trajectory.append({k: float(row[k]) for k in TRAJECTORY_COLUMNS})
                except (TypeError, ValueError):
                    continue
    j.events = read_events(folder / EVENTS_FILE)
    return j


def read_events(path: Path) -> list[dict]:
    """``events.jsonl``'s records so far (a torn last line, being written, is skipped)."""
    return read_states(path)
