"""Run folders that are never overwritten: one per start, ``LOG_DIR/fly-TIMESTAMP`` with
``LOG_DIR/current`` a link to the newest, and ``run.json`` saying whether the run finished.

A start that finds the previous run unfinished (a crash, kill -9, a power cut: systemd's
``Restart=on-failure`` starts the companion again mid-flight) reports it, so the companion
does not take control again until the pilot or the ground station engages GUIDED/OFFBOARD.
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

RUN_FILE = "run.json"
log = logging.getLogger("beesight.run")


def log_to(path: Path, clock) -> logging.Handler:
    """The ``beesight`` loggers into ``path``, stamped by ``clock()``'s time."""
    from beesight.companion.clock import ClockFormatter

    handler = logging.FileHandler(path, mode="w")
    handler.setFormatter(ClockFormatter(clock))
    root = logging.getLogger("beesight")
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    return handler


def remove_log(handler: logging.Handler | None) -> None:
    if handler is not None:
        logging.getLogger("beesight").removeHandler(handler)
        handler.close()


def _unfinished(folder: Path) -> bool:
    try:
        return not json.loads((folder / RUN_FILE).read_text()).get("finished", False)
    except (OSError, ValueError):
        return False  # no record: not one of ours, or from before records


def _free(path: Path) -> Path:
    """``path``, or the first ``NAME-N`` beside it, if it already holds a run (its run.json)."""
    if not (path / RUN_FILE).exists() and not path.is_symlink():
        return path
    n = 1
    while (candidate := path.with_name(f"{path.name}-{n}")).exists():
        n += 1
    return candidate


@dataclass
class RunDir:
    path: Path
    previous_unfinished: Path | None

    def report_previous(self) -> None:
        if self.previous_unfinished is not None:
            log.warning(
                "the previous run (%s) did not finish: not taking control until the pilot or"
                " the ground station engages GUIDED/OFFBOARD",
                self.previous_unfinished,
            )

    def start(self) -> None:
        self.path.mkdir(parents=True, exist_ok=True)
        self._write(
            {"started_unix_s": round(time.time(), 3), "pid": os.getpid(), "finished": False}
        )

    def finish(self, how: str) -> None:
        try:
            record = json.loads((self.path / RUN_FILE).read_text())
        except (OSError, ValueError):
            record = {}
        record |= {"finished": True, "ended_unix_s": round(time.time(), 3), "end": how}
        self._write(record)

    def _write(self, record: dict) -> None:
        tmp = self.path / (RUN_FILE + ".tmp")
        tmp.write_text(json.dumps(record, indent=2))
        tmp.replace(self.path / RUN_FILE)


def open_run_dir(explicit: Path | None, base: Path) -> RunDir:
    """``explicit`` (``--log-dir``): that folder (a harness may have put its own files there),
    or the first free ``NAME-N`` beside it when it already holds a companion run; a folder
    named ``current`` is taken as the base. Else
    ``base/fly-TIMESTAMP``, with ``base/current`` pointed at it."""
    if explicit is not None and explicit.name != "current":
        previous = explicit if _unfinished(explicit) else None
        run = RunDir(_free(explicit), previous)
        run.start()
        return run
    if explicit is not None:
        base = explicit.parent
    base.mkdir(parents=True, exist_ok=True)
    current = base / "current"
    previous = current.resolve() if current.is_symlink() else None
    if current.is_dir() and not current.is_symlink():  # an old layout's folder: keep it
        current.rename(_free(base / f"fly-{time.strftime('%Y%m%d-%H%M%S')}-old"))
    run = RunDir(
        _free(base / time.strftime("fly-%Y%m%d-%H%M%S")),
        previous if previous is not None and _unfinished(previous) else None,
    )
    run.start()
    tmp = base / ".current.tmp"
    if tmp.is_symlink() or tmp.exists():
        tmp.unlink()
    tmp.symlink_to(run.path.name)
    tmp.replace(current)
    return run
