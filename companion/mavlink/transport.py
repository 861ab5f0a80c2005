"""Byte transports under the MAVLink link: the link cannot tell which it has.

- :class:`MavutilTransport`: pymavlink's udp / tcp / serial connections, picked by the
  connection string (``udpin:127.0.0.1:14540``, ``udpout:127.0.0.1:14550``,
  ``tcp:127.0.0.1:5760``, ``/dev/ttyAMA0,921600``); only their raw byte I/O is used, the
  link encodes and parses MAVLink itself.
- :class:`MemoryTransport`: one end of an in-memory pipe (the lockstep SITL). Its waits go
  through an injected ``wait`` function, so in lockstep a wait advances the simulation.

The interface is httpx's idea of a transport: ``write(bytes)``, ``read() -> bytes`` (never
blocks), ``wait(timeout_s)`` (until something may be read), ``close()``.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from typing import Protocol

from beesight.companion.mavlink.dialect import mavutil


class Transport(Protocol):
    def write(self, data: bytes) -> None: ...

    def read(self) -> bytes:
        """Everything that has arrived (b"" when nothing); never blocks."""
        ...

    def wait(self, timeout_s: float) -> None:
        """Return when data may be read, or after ``timeout_s``."""
        ...

    def close(self) -> None: ...


class MavutilTransport:
    """A pymavlink connection used for its bytes only."""

    READ_CHUNK = 65535

    def __init__(self, url: str, source_system: int, source_component: int) -> None:
        self.url = url
        self.conn = mavutil.mavlink_connection(
            url,
            source_system=source_system,
            source_component=source_component,
            autoreconnect=True,
        )

    def write(self, data: bytes) -> None:
        self.conn.write(data)

    def read(self) -> bytes:
        chunks = []
        for _ in range(256):  # bounded: a flood cannot starve the loop
            data = self.conn.recv(self.READ_CHUNK)
            if not data:
                break
            chunks.append(bytes(data) if not isinstance(data, str) else data.encode("latin-1"))
        return b"".join(chunks)

    def wait(self, timeout_s: float) -> None:
        self.conn.select(timeout_s)

    def close(self) -> None:
        self.conn.close()


class MemoryTransport:
    """One end of an in-memory byte pipe; make a connected pair with :func:`memory_pipe`."""

    def __init__(self, wait: Callable[[float, Callable[[], bool]], None]) -> None:
        self._inbox: deque[bytes] = deque()
        self._wait = wait
        self.peer: MemoryTransport | None = None
        self.closed = False
        self.bytes_written = 0

    def write(self, data: bytes) -> None:
        if self.peer is not None and not self.peer.closed:
            self.peer._inbox.append(bytes(data))
            self.bytes_written += len(data)

    def read(self) -> bytes:
        if not self._inbox:
            return b""
        data = b"".join(self._inbox)
        self._inbox.clear()
        return data

    def read_datagram(self) -> bytes:
        """The oldest write of the peer, whole (b"" when none): for endpoints that parse each
        datagram on its own, as the SITL's UDP server does."""
        return self._inbox.popleft() if self._inbox else b""

    @property
    def pending(self) -> bool:
        return bool(self._inbox)

    def wait(self, timeout_s: float) -> None:
        if not self._inbox:
            self._wait(timeout_s, lambda: bool(self._inbox))

    def close(self) -> None:
        self.closed = True


def memory_pipe(
    wait: Callable[[float, Callable[[], bool]], None],
) -> tuple[MemoryTransport, MemoryTransport]:
    """Two connected ends; ``wait(timeout_s, ready)`` is how either end waits for data."""
    a, b = MemoryTransport(wait), MemoryTransport(wait)
    a.peer, b.peer = b, a
    return a, b


def open_transport(url: str, source_system: int, source_component: int) -> Transport:
    return MavutilTransport(url, source_system, source_component)


def open_transport_retrying(
    url: str, source_system: int, source_component: int, timeout_s: float
) -> Transport:
    """:func:`open_transport`, tried again every half second for ``timeout_s`` while the
    connection is refused or the device is not there yet (a flight controller or SITL still
    booting); then the last error."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return open_transport(url, source_system, source_component)
        except OSError as exc:  # refused, no such device (yet)
            if time.monotonic() >= deadline:
                raise OSError(f"{exc} (for {timeout_s:g} s)") from None
            time.sleep(0.5)


__all__ = [
    "MavutilTransport",
    "MemoryTransport",
    "Transport",
    "memory_pipe",
    "open_transport",
    "open_transport_retrying",
]
