"""Camera sources picked by a string, each behind one small interface.

- ``/dev/video0`` or ``0``: a V4L2 device (OpenCV's V4L2 backend);
- ``file:flight.mp4`` or a path to a video file: a recorded flight played at its own frame
  rate, as a camera would deliver it;
- ``rtsp://...``, ``http://...`` (e.g. the SITL camera ``http://127.0.0.1:8080/stream.mjpg``,
  or mjpg-streamer on a companion board): a network stream.

A source that fails to open raises :class:`CameraError`, never falls back to anything. Live
sources are read by a background thread that keeps only the newest frame, so the control
loop never waits on the camera; ``latest()`` returns it with its capture time (a V4L2
device's buffer timestamp where it is plausible, else the arrival time). A source that
stops mid-flight is reopened with backoff while the loop's stale-frame hold keeps the vehicle
safe; the camera failsafe acts on how long no frame has come.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import cv2

from beesight.companion.clock import Clock, MonotonicClock
from beesight.companion.loop.frame_timing import capture_time_s
from beesight.config.errors import BeesightError
from beesight.vision.types import Frame

log = logging.getLogger("beesight.camera")


class CameraError(BeesightError):
    """A camera source cannot be opened or read."""


def _open_capture(source: str) -> tuple[cv2.VideoCapture, str]:
    if source.startswith("file:"):
        path = Path(source[len("file:") :])
        if not path.is_file():
            raise CameraError(f"video file not found: {path}")
        return cv2.VideoCapture(str(path)), "file"
    if source.isdigit():
        return cv2.VideoCapture(int(source), cv2.CAP_V4L2), "device"
    if source.startswith("/dev/video"):
        if not Path(source).exists():
            raise CameraError(f"no such camera device: {source}")
        return cv2.VideoCapture(source, cv2.CAP_V4L2), "device"
    if "://" in source:
        return cv2.VideoCapture(source), "stream"
    path = Path(source)
    if path.is_file():
        return cv2.VideoCapture(str(path)), "file"
    raise CameraError(
        f"cannot tell what camera {source!r} is: use /dev/videoN, an index, "
        f"file:PATH or an rtsp:// / http:// URL"
    )


@dataclass(frozen=True)
class DeviceRequest:
    """What a V4L2 device is asked for at open (from ``[camera]``)."""

    width_px: int
    height_px: int
    fps: float
    fourcc: str  # "" = leave the device's


def fourcc_text(code: float) -> str:
    n = int(code)
    return "".join(chr((n >> (8 * i)) & 0xFF) for i in range(4)).strip("\x00")


def refused_settings(asked: DeviceRequest, got: DeviceRequest) -> list[str]:
    """What the device did not take, as readable lines (pure)."""
    out = []
    if (got.width_px, got.height_px) != (asked.width_px, asked.height_px):
        out.append(
            f"size {asked.width_px}x{asked.height_px} asked, {got.width_px}x{got.height_px} given"
        )
    if got.fps > 0 and abs(got.fps - asked.fps) > 0.01 * asked.fps:
        out.append(f"{asked.fps:g} fps asked, {got.fps:g} given")
    if asked.fourcc and got.fourcc and got.fourcc != asked.fourcc:
        out.append(f"pixel format {asked.fourcc} asked, {got.fourcc} given")
    return out


def configure_device(cap: cv2.VideoCapture, asked: DeviceRequest) -> list[str]:
    """Ask a V4L2 device for size, rate and pixel format, read back what it took, and
    return what it refused (logged by the caller; the aspect check in the vision pipeline
    refuses frames that could not be interpreted)."""
    if asked.fourcc:
        cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*asked.fourcc))
    cap.set(cv2.CAP_PROP_FRAME_WIDTH, asked.width_px)
    cap.set(cv2.CAP_PROP_FRAME_HEIGHT, asked.height_px)
    cap.set(cv2.CAP_PROP_FPS, asked.fps)
    got = DeviceRequest(
        int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
        int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        float(cap.get(cv2.CAP_PROP_FPS)),
        fourcc_text(cap.get(cv2.CAP_PROP_FOURCC)),
    )
    return refused_settings(asked, got)


class Camera(Protocol):
    """What the avoidance loop needs of a camera: the newest frame (stamped on the loop's
    clock), a wait for the next one, and whether the source still lives. Implemented by
    :class:`OpenCvCamera` on a board and by the SITL's virtual camera in lockstep."""

    alive: bool
    reason: str

    def latest(self) -> Frame | None:
        """The newest Frame not yet returned, or None."""
        ...

    def wait(self, timeout_s: float) -> bool:
        """Block until a new frame arrives or ``timeout_s`` passes."""
        ...

    def close(self) -> None: ...


RECONNECT_FIRST_S = 0.2  # backoff between reopen attempts: 0.2, 0.4, 0.8 ... 2 s
RECONNECT_MAX_S = 2.0
READ_FAILURES_TO_REOPEN = 5  # failed reads in a row (~0.25 s) before the source is reopened


class OpenCvCamera:
    """An opened OpenCV source, read by a background thread that keeps only the newest frame,
    stamped on the loop's clock when it arrives. ``latest()`` -> the newest Frame not yet
    returned, or None.

    - A live source (device, stream) that stops delivering is reopened with backoff
      (0.2 s doubling to 2 s), for ever: meanwhile no frames come, so the loop's stale-frame
      hold keeps the vehicle safe, and only a camera gone longer than ``camera_lost_s``
      triggers the camera-lost action (by the frames' age, in the failsafe rules).
    - A file plays at its own frame rate (its FPS, else ``fallback_fps``), its frames
      stamped on the loop's clock as they are played; at its end the source is dead
      (``alive == False``). ``beesight replay`` reads files frame by frame for analysis.
    - ``close()`` is safe while the thread is inside a read: the capture is released by
      whichever of them holds it last.
    """

    def __init__(
        self,
        source: str,
        clock: Clock | None = None,
        fallback_fps: float = 10.0,
        device: DeviceRequest | None = None,
    ) -> None:
        self.source = source
        self.clock = clock or MonotonicClock()
        cap, kind = _open_capture(source)
        if not cap.isOpened():
            cap.release()
            raise CameraError(f"camera {source!r} failed to open")
        self.kind = kind
        self.refused: list[str] = []
        if kind == "device" and device is not None:
            self.refused = configure_device(cap, device)
            for line in self.refused:
                log.warning("camera %s: %s", source, line)
        fps = cap.get(cv2.CAP_PROP_FPS) if kind == "file" else 0.0
        self.period_s = 1.0 / (fps if 0.5 < fps < 500.0 else fallback_fps)
        self._cap: cv2.VideoCapture | None = cap
        self._cap_lock = threading.Lock()  # held by the reader during read(), by close()
        self._lock = threading.Lock()
        self._frame: Frame | None = None
        self._fresh = False
        self._new = threading.Event()
        self._index = 0
        self._capture_msec = 0.0
        self.alive = True
        self.reason = ""
        self.reconnects = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()

    def _read(self):
        with self._cap_lock:
            if self._cap is None:
                return None
            ok, image = self._cap.read()
            # a V4L2 device stamps each buffer when it was captured (CLOCK_MONOTONIC, ms)
            pos_msec = self._cap.get(cv2.CAP_PROP_POS_MSEC) if self.kind == "device" else 0.0
        self._capture_msec = pos_msec
        return image if ok and image is not None else None

    def _publish(self, image) -> None:
        arrival_s = self.clock.now()
        stamp_s = arrival_s
        if self.kind == "device" and isinstance(self.clock, MonotonicClock):
            stamp_s = capture_time_s(self._capture_msec, arrival_s)
        frame = Frame(image, stamp_s, self._index)
        self._index += 1
        with self._lock:
            self._frame, self._fresh = frame, True
        self._new.set()

    def _run(self) -> None:
        if self.kind == "file":
            self._play_file()
        else:
            self._follow_live()
        with self._cap_lock:  # the last holder releases
            if self._cap is not None:
                self._cap.release()
                self._cap = None

    def _play_file(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            image = self._read()
            if image is None:
                self.alive = False
                self.reason = "end of video file"
                self._new.set()
                return
            self._publish(image)
            next_t += self.period_s
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def _follow_live(self) -> None:
        failures = 0
        while not self._stop.is_set():
            image = self._read()
            if image is not None:
                failures = 0
                self._publish(image)
                continue
            failures += 1
            if failures < READ_FAILURES_TO_REOPEN:
                self._stop.wait(0.05)
                continue
            self._reopen()
            failures = 0

    def _reopen(self) -> None:
        log.warning("camera %s stopped delivering frames: reconnecting", self.source)
        with self._cap_lock:
            if self._cap is not None:
                self._cap.release()
                self._cap = None
        delay = RECONNECT_FIRST_S
        while not self._stop.wait(delay):
            try:
                cap, _ = _open_capture(self.source)
            except CameraError as exc:
                log.debug("camera %s: %s", self.source, exc)
                cap = None
            if cap is not None and cap.isOpened():
                with self._cap_lock:
                    self._cap = cap
                self.reconnects += 1
                log.warning("camera %s reconnected (%d)", self.source, self.reconnects)
                return
            if cap is not None:
                cap.release()
            delay = min(RECONNECT_MAX_S, 2.0 * delay)

    def latest(self) -> Frame | None:
        with self._lock:
            self._new.clear()
            if not self._fresh:
                return None
            self._fresh = False
            return self._frame

    def wait(self, timeout_s: float) -> bool:
        """Block until a new frame arrives or ``timeout_s`` passes."""
        return self._new.wait(timeout_s)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        if self._cap_lock.acquire(timeout=0.1):  # else the reader, still in read(), will
            try:
                if self._cap is not None:
                    self._cap.release()
                    self._cap = None
            finally:
                self._cap_lock.release()


def read_video(path: str):
    """Every frame of a video file in order, stamped with the file's own times (offline
    analysis: ``beesight replay``)."""
    source = path if path.startswith("file:") else f"file:{path}"
    cap, _ = _open_capture(source)
    if not cap.isOpened():
        cap.release()
        raise CameraError(f"video {path!r} failed to open")
    try:
        index = 0
        while True:
            ok, image = cap.read()
            if not ok or image is None:
                return
            yield Frame(image, cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0, index)
            index += 1
    finally:
        cap.release()


def open_camera(
    source: str,
    clock: Clock | None = None,
    fallback_fps: float = 10.0,
    device: DeviceRequest | None = None,
) -> OpenCvCamera:
    return OpenCvCamera(source, clock, fallback_fps, device)
