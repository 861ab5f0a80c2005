"""The loop's files in its run folder: ``frames.csv`` and ``timing.csv`` per frame,
``map.npz`` (the frontal stage's map), ``states.jsonl`` (each change of the failsafe
state, typed, for tools that judge a flight) and ``summary.json``."""

from __future__ import annotations

import json
import time
from pathlib import Path

from beesight.companion.loop.events import FrameEvent
from beesight.companion.loop.failsafe import Assessment
from beesight.companion.loop.flight_log import TIMING_COLUMNS, FrameLog, frame_row
from beesight.companion.loop.map_log import MapLog
from beesight.companion.loop.stats import LoopSummary

STATES_FILE = "states.jsonl"


class StateLog:
    """One JSON line per change of the failsafe state: ``t_s`` on the loop's clock,
    ``unix_s`` the wall time (to line up with another process's records), ``from``, ``to``
    (:class:`~beesight.companion.loop.failsafe.Reason` values) and ``action``."""

    def __init__(self, path: Path, append: bool = False) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(path, "a" if append else "w")  # noqa: SIM115 - close()
        self.path = path

    def change(self, t_s: float, old: Assessment, new: Assessment) -> None:
        row = {"t_s": round(t_s, 4), "unix_s": round(time.time(), 4)}
        row |= {"from": old.reason.value, "to": new.reason.value, "action": new.action.value}
        self._fh.write(json.dumps(row) + "\n")
        self._fh.flush()  # a killed companion leaves every change it made

    def close(self) -> None:
        self._fh.close()


def read_states(path: Path) -> list[dict]:
    """The records of a JSON-lines log, a :class:`StateLog`'s or the SITL journal's events
    (a truncated last line, being written, is skipped; no file: none)."""
    rows = []
    if not path.exists():
        return rows
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


class RunLogs:
    """The loop's run-folder files (``frontal``: the stage whose map is logged, or None;
    ``append``: a mission's later legs go on with the files its first leg began)."""

    def __init__(self, log_dir: Path, frontal, append: bool) -> None:
        self.dir = log_dir
        self.frames = FrameLog(log_dir / "frames.csv", append=append)
        self.timing = FrameLog(log_dir / "timing.csv", TIMING_COLUMNS, append)
        self.map = MapLog(log_dir / "map.npz", frontal, append) if frontal else None
        self.states = StateLog(log_dir / STATES_FILE, append)

    def frame(self, event: FrameEvent) -> None:
        self.frames.row(frame_row(event))
        self.timing.row({"frame": event.index, "process_ms": event.process_ms})
        if self.map is not None:
            self.map.on_frame(event)

    def close(self, summary: LoopSummary) -> None:
        summary.write(self.dir / "summary.json")
        for f in (self.frames, self.timing, self.map, self.states):
            if f is not None:
                f.close()
