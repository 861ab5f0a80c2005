"""Fault injection between the processes, never inside the code under test.

:class:`UdpFaultProxy` sits between the companion and the autopilot on real UDP sockets and
drops, delays (latency + jitter), duplicates and reorders datagrams, or cuts the link for an
outage window, in both directions, from a seeded generator. :class:`CameraFaultProxy` reads
the SITL's MJPEG stream and republishes it with frame drops, freezes, black frames, noise
bursts or a disconnect.
"""

from __future__ import annotations

import heapq
import itertools
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from beesight.sitl.render.mjpeg import MjpegServer


@dataclass(frozen=True)
class LinkFaults:
    loss: float = 0.0  # probability a datagram is dropped
    latency_s: float = 0.0
    jitter_s: float = 0.0  # uniform extra delay in [0, jitter]
    duplicate: float = 0.0  # probability a datagram is sent twice
    reorder: float = 0.0  # probability a datagram is held back by 3x the jitter
    outage_start_s: float | None = None  # from the proxy's start
    outage_s: float = 0.0


class UdpFaultProxy:
    """Companion -> ``listen_port`` -> proxy -> ``upstream`` (the autopilot's udpin), and
    back. Bounded: it runs until ``close()``."""

    def __init__(
        self,
        upstream: tuple[str, int],
        faults: LinkFaults,
        seed: int = 0,
        listen_port: int = 0,
        on_inbound: Callable[[bytes], None] | None = None,
        drop_if: Callable[[bytes, bool], bool] | None = None,
    ) -> None:
        self.faults = faults
        self.on_inbound = on_inbound  # sees each of the companion's datagrams as it arrives
        self.drop_if = drop_if  # (datagram, inbound) -> True: dropped (a stalled message)
        self.rng = np.random.default_rng(seed)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", listen_port))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.upstream = upstream
        self.client: tuple | None = None
        for s in (self.front, self.back):
            s.setblocking(False)
        self._queue: list = []
        self._seq = itertools.count()
        self._stop = threading.Event()
        self.t0 = time.monotonic()
        self.counts = {"received": 0, "forwarded": 0, "dropped": 0, "duplicated": 0}
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return self.front.getsockname()[1]

    def _in_outage(self, now: float) -> bool:
        f = self.faults
        if f.outage_start_s is None:
            return False
        t = now - self.t0
        return f.outage_start_s <= t < f.outage_start_s + f.outage_s

    def _schedule(self, data: bytes, sock: socket.socket, dest) -> None:
        f, now = self.faults, time.monotonic()
        if dest is None or self._in_outage(now) or self.rng.random() < f.loss:
            self.counts["dropped"] += 1
            return
        copies = 2 if self.rng.random() < f.duplicate else 1
        self.counts["duplicated"] += copies - 1
        for _ in range(copies):
            delay = f.latency_s + f.jitter_s * self.rng.random()
            if self.rng.random() < f.reorder:
                delay += 3 * max(f.jitter_s, 0.02)
            heapq.heappush(self._queue, (now + delay, next(self._seq), data, sock, dest))

    def _run(self) -> None:
        while not self._stop.is_set():
            wait = 0.005
            if self._queue:
                wait = max(0.0, min(wait, self._queue[0][0] - time.monotonic()))
            ready, _, _ = select.select([self.front, self.back], [], [], wait)
            for sock in ready:
                inbound = sock is self.front
                while True:  # drain: a burst must not back up in the kernel
                    try:
                        data, addr = sock.recvfrom(65535)
                    except (BlockingIOError, ConnectionRefusedError):
                        break
                    self.counts["received"] += 1
                    if self.drop_if is not None and self.drop_if(data, inbound):
                        self.counts["dropped"] += 1
                        if inbound:
                            self.client = addr
                        continue
                    if inbound:
                        self.client = addr
                        if self.on_inbound is not None:
                            self.on_inbound(data)
                        self._schedule(data, self.back, self.upstream)
                    else:
                        self._schedule(data, self.front, self.client)
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, data, sock, dest = heapq.heappop(self._queue)
                try:
                    sock.sendto(data, dest)
                    self.counts["forwarded"] += 1
                except OSError:
                    pass

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.front.close()
        self.back.close()


@dataclass(frozen=True)
class CameraFaults:
    drop: float = 0.0  # probability a frame is not republished
    freeze_start_s: float | None = None
    freeze_s: float = 0.0
    black_start_s: float | None = None
    black_s: float = 0.0
    noise_start_s: float | None = None
    noise_s: float = 0.0
    noise_std: float = 40.0
    disconnect_at_s: float | None = None
    rate_multiple: int = 1  # each frame republished this many times, evenly spread: a faster camera


class CameraFaultProxy:
    """Republishes ``upstream_url`` (MJPEG) at ``url`` with :class:`CameraFaults`."""

    def __init__(self, upstream_url: str, faults: CameraFaults, seed: int = 0) -> None:
        self.faults = faults
        self.rng = np.random.default_rng(seed)
        self.server = MjpegServer(port=0)
        self.upstream_url = upstream_url
        self._stop = threading.Event()
        self.t0 = time.monotonic()
        self.disconnected = False
        self.frozen = False  # set: the last frame is republished instead of new ones
        self._last = None
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return self.server.url

    @staticmethod
    def _window(t: float, start: float | None, length: float) -> bool:
        return start is not None and start <= t < start + length

    def _run(self) -> None:
        cap = cv2.VideoCapture(self.upstream_url)
        f = self.faults
        i = 0
        while not self._stop.is_set():
            ok, img = cap.read()
            if not ok:
                time.sleep(0.05)
                continue
            t = time.monotonic() - self.t0
            if f.disconnect_at_s is not None and t >= f.disconnect_at_s:
                self.disconnected = True
                self.server.close()
                break
            if self._window(t, f.freeze_start_s, f.freeze_s) or self.rng.random() < f.drop:
                continue
            if self._window(t, f.black_start_s, f.black_s):
                img = np.zeros_like(img)
            elif self._window(t, f.noise_start_s, f.noise_s):
                noise = self.rng.normal(0, f.noise_std, img.shape)
                img = np.clip(img + noise, 0, 255).astype(np.uint8)
            if self.frozen and self._last is not None:
                img = self._last  # a frozen source: the same picture, still delivered
            self._last = img
            for k in range(f.rate_multiple):
                if k:
                    time.sleep(0.1 / f.rate_multiple)  # the SITL camera's 10 fps, multiplied
                self.server.publish(img, i)
                i += 1
        cap.release()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        if not self.disconnected:
            self.server.close()
