"""Camera sources picked by a string, each behind one small interface.

- ``/dev/video0`` or ``0``: a V4L2 device (OpenCV's V4L2 backend);
- ``file:flight.mp4`` or a path to a video file: replay of a recorded flight (frame times
  from the file, played as fast as it is read);
- ``rtsp://...``, ``http://...`` (e.g. the SITL camera ``http://127.0.0.1:8080/stream.mjpg``,
  or mjpg-streamer on a companion board): a network stream.

A source that fails to open raises :class:`CameraError`, never falls back to anything. Live
sources are read by a background thread that keeps only the newest frame, so the control
loop never waits on the camera; ``latest()`` returns it with its capture time. A source that
dies mid-flight stops producing frames and reports ``alive == False``: the companion's camera
failsafe takes it from there.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Protocol

import cv2

from companion.clock import Clock, MonotonicClock
from vision.errors import BeesightError
from vision.types import Frame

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


class OpenCvCamera:
    """An opened OpenCV source. ``latest()`` -> the newest Frame not yet returned, or None."""

    def __init__(self, source: str, clock: Clock | None = None) -> None:
        self.source = source
        self.clock = clock or MonotonicClock()
        cap, kind = _open_capture(source)
        if not cap.isOpened():
            cap.release()
            raise CameraError(f"camera {source!r} failed to open")
        self.kind = kind
        self._cap = cap
        self._lock = threading.Lock()
        self._frame: Frame | None = None
        self._fresh = False
        self._new = threading.Event()
        self._index = 0
        self.alive = True
        self.reason = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if kind != "file":
            self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
            self._thread.start()

    def _grab(self) -> Frame | None:
        ok, image = self._cap.read()
        if not ok or image is None:
            return None
        # replay: the file's own frame times; live: when the frame reached us
        file_t = self._cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0 if self.kind == "file" else 0.0
        t = file_t if self.kind == "file" else self.clock.now()
        frame = Frame(image, t, self._index)
        self._index += 1
        return frame

    def _run(self) -> None:
        failures = 0
        while not self._stop.is_set():
            frame = self._grab()
            if frame is None:
                failures += 1
                if failures >= 5:
                    self.alive = False
                    self.reason = "camera stopped delivering frames"
                    log.warning("camera %s: %s", self.source, self.reason)
                    self._new.set()
                    return
                time.sleep(0.05)
                continue
            failures = 0
            with self._lock:
                self._frame, self._fresh = frame, True
            self._new.set()

    def latest(self) -> Frame | None:
        if self.kind == "file":  # replay: every frame in order
            frame = self._grab()
            if frame is None:
                self.alive = False
                self.reason = "end of video file"
            return frame
        with self._lock:
            self._new.clear()
            if not self._fresh:
                return None
            self._fresh = False
            return self._frame

    def wait(self, timeout_s: float) -> bool:
        """Block until a new frame arrives or ``timeout_s`` passes (files: never block)."""
        if self.kind == "file":
            return True
        return self._new.wait(timeout_s)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._cap.release()


def open_camera(source: str, clock: Clock | None = None) -> OpenCvCamera:
    return OpenCvCamera(source, clock)
