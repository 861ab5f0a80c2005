"""The companion's clock, injected: real time on a board, simulated time in the lockstep SITL.

The loop, the link and the mission read time and wait only through a :class:`Clock`, so the
SITL can run them unchanged on a simulated clock whose waits advance the simulation.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Protocol

log = logging.getLogger("beesight.clock")


class Timer(Protocol):
    def cancel(self) -> None: ...


class Clock(Protocol):
    def now(self) -> float:
        """Seconds on a monotonic clock (the loop's time base: frame stamps, deadlines)."""
        ...

    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` pass."""
        ...

    def spent(self, wall_s: float) -> None:
        """The loop just spent ``wall_s`` of wall time computing. On a real clock that time
        has already passed; a simulated clock charges it (or a set latency) to sim time."""
        ...

    def unix_s(self) -> float:
        """Seconds since the Unix epoch, for log stamps (.tlog)."""
        ...

    def every(self, period_s: float, fn: Callable[[], None]) -> Timer:
        """Call ``fn`` every ``period_s`` whatever the caller is doing (a thread on a real
        clock; on a simulated clock, as simulated time passes)."""
        ...


class MonotonicClock:
    """Real time: ``time.monotonic`` for the loop, ``time.time`` for log stamps."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0.0:
            time.sleep(seconds)

    def spent(self, wall_s: float) -> None:
        return None

    def unix_s(self) -> float:
        return time.time()

    def every(self, period_s: float, fn: Callable[[], None]) -> Timer:
        return _ThreadTimer(period_s, fn)


class _ThreadTimer:
    """A daemon thread calling ``fn`` at a fixed rate (drift-free deadlines); an exception
    in ``fn`` is logged and the timer goes on."""

    def __init__(self, period_s: float, fn: Callable[[], None]) -> None:
        self._stop = threading.Event()
        self._period_s = period_s
        self._fn = fn
        self._thread = threading.Thread(target=self._run, name="timer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        deadline = time.monotonic()
        while not self._stop.is_set():
            deadline += self._period_s
            if self._stop.wait(max(0.0, deadline - time.monotonic())):
                return
            try:
                self._fn()
            except Exception:  # the stream must outlive one bad send
                log.exception("timer callback failed")
            if time.monotonic() - deadline > self._period_s:  # fell behind: no burst
                deadline = time.monotonic()

    def cancel(self) -> None:
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)


class ClockFormatter(logging.Formatter):
    """Log lines stamped by the mission's clock (Unix time on a board; in the lockstep SITL
    the simulated time, on the same epoch as its .tlog files)."""

    def __init__(self, clock: Callable[[], Clock | None]) -> None:
        super().__init__("%(asctime)s %(levelname)s %(name)s: %(message)s")
        self._clock = clock

    def formatTime(self, record, datefmt=None):  # noqa: N802 - logging's name
        clock = self._clock()
        t = clock.unix_s() if clock is not None else record.created
        # logging's own layout (local time, comma before the milliseconds)
        return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(t)) + f",{int(t * 1e3) % 1000:03d}"


__all__ = ["Clock", "ClockFormatter", "MonotonicClock", "Timer"]
