"""The outside parties of ``beesight bench safety``: the companion's console read as it
prints (the phases it announces), and a ground station on the SITL's TCP port."""

from __future__ import annotations

import subprocess
import threading
import time

from beesight.companion.mavlink.dialect import mavlink, mavutil
from beesight.companion.mavlink.modes import Autopilot, Mode, mode_numbers


class Console:
    """The companion's console, read by a thread: each line with its wall time."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.lines: list[tuple[float, str]] = []
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._thread.start()

    def _read(self, proc) -> None:
        for line in proc.stdout:
            with self._cond:
                self.lines.append((time.time(), line.rstrip()))
                self._cond.notify_all()
        with self._cond:
            self.lines.append((time.time(), "<eof>"))
            self._cond.notify_all()

    def wait_for(self, text: str, timeout_s: float) -> float | None:
        """Wall time of the first line containing ``text``; None at timeout or EOF."""
        deadline = time.time() + timeout_s
        with self._cond:
            while True:
                for t, line in self.lines:
                    if text in line:
                        return t
                    if line == "<eof>":
                        return None
                left = deadline - time.time()
                if left <= 0:
                    return None
                self._cond.wait(left)

    def text(self) -> str:
        return "\n".join(line for _, line in self.lines)


class Gcs:
    """A ground station on the SITL's TCP port (system 255): what a pilot switches."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(
            f"tcp:127.0.0.1:{port}", source_system=255, source_component=190
        )

    def set_mode(self, autopilot: str, mode: Mode) -> None:
        numbers = (*mode_numbers(Autopilot(autopilot), mode), 0)[:2]
        params = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *numbers)
        for _ in range(3):
            self.conn.mav.command_long_send(
                1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, *params, 0, 0, 0, 0
            )
            time.sleep(0.05)

    def close(self) -> None:
        self.conn.close()
