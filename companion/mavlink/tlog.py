"""MAVLink telemetry logs (.tlog) in pymavlink's format."""

from __future__ import annotations

import struct
from pathlib import Path

TLOG_EPOCH_US = 1_767_225_600_000_000  # 2026-01-01T00:00:00Z: sim time 0 in the .tlog


class TlogWriter:
    """pymavlink's .tlog format: per message an 8-byte big-endian microsecond timestamp and
    the raw packet. ``t_s`` counts from ``epoch_us``: simulation time in the harness (so a
    run's log repeats), Unix time in the companion (``epoch_us=0``)."""

    def __init__(self, path: Path, epoch_us: int = TLOG_EPOCH_US) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(path, "wb")  # noqa: SIM115 - closed in close()
        self.path = path
        self.epoch_us = epoch_us

    def write(self, t_s: float, packet: bytes) -> None:
        self._fh.write(struct.pack(">Q", self.epoch_us + int(t_s * 1e6)) + packet)

    def flush(self) -> None:
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()
