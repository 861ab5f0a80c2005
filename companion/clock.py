"""The companion's clock, injected: real time on a board, simulated time in the lockstep SITL.

The loop, the link and the mission read time and wait only through a :class:`Clock`, so the
SITL can run them unchanged on a simulated clock whose waits advance the simulation.
"""

from __future__ import annotations

import time
from typing import Protocol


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


__all__ = ["Clock", "MonotonicClock"]
