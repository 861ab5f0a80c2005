"""SIGINT and SIGTERM for an object's whole life, handed to one callback (the mission's
stop request), and the previous handlers restored at the end."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopSignals:
    """Installs ``on_signal(name)`` for SIGINT and SIGTERM (main thread only: signals reach
    no other; the harness's own missions run elsewhere and are stopped by the harness)."""

    def __init__(self, on_signal: Callable[[str], None]) -> None:
        self._previous: dict = {}
        if threading.current_thread() is not threading.main_thread():
            return
        for s in STOP_SIGNALS:
            self._previous[s] = signal.getsignal(s)
            signal.signal(s, lambda signum, _frame: on_signal(signal.Signals(signum).name))

    def restore(self) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous = {}
