"""Frame timing from what the camera really delivers, and a frozen-camera detector.

- :class:`FrameTiming` measures the source's delivered frame period (the median of the last
  arrivals' intervals) and decides per arriving frame: a *burst* (closer than half the
  measured period to the one before: a stream's buffer draining, its stamps are arrival
  times, so the flow from it would read too fast), *skip* (the source runs faster than the
  configured rate: the loop keeps to ``[camera] fps``, as the fuzzy scaling assumes), or
  process. Its stale limit is the configured one, or 2.5 measured periods if longer.
- :class:`FrozenDetector` says a camera is frozen when its image stays unchanged (within
  noise, on a 40 x 25 area-averaged copy) for ``frozen_s`` while the autopilot says the
  vehicle moves: a frozen source, or a camera that is not the one on this vehicle.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

BURST_FRACTION = 0.5  # of the measured period: closer frames come in a burst
SKIP_FRACTION = 0.75  # of the configured period: a sooner frame is skipped
PERIODS_KEPT = 15
STALE_PERIODS = 2.5
MOVING_M_S = 0.3  # the vehicle moves faster than this: its image must change
UNCHANGED_GREY = 0.6  # mean |difference| of the small copies (grey levels) below this
SMALL_SIZE = (40, 25)
FEATURELESS_GREY = 3.0  # the small copy's spread below this: nothing to compare


def capture_time_s(pos_msec: float, arrival_s: float, max_age_s: float = 1.0) -> float:
    """A V4L2 buffer's capture time (OpenCV's CAP_PROP_POS_MSEC on the V4L2 backend is the
    buffer's CLOCK_MONOTONIC timestamp in ms, the clock of ``time.monotonic`` on Linux) if
    it is plausible (at most ``max_age_s`` before the arrival, not after it); else the
    arrival time."""
    t = pos_msec / 1000.0
    if math.isfinite(t) and 0.0 <= arrival_s - t <= max_age_s:
        return t
    return arrival_s


class FrameTiming:
    """Per arriving frame: ``classify(t_s)`` -> "burst", "skip" or "process"."""

    def __init__(self, fps: float, stale_frame_ms: float) -> None:
        self.period_s = 1.0 / fps
        self.stale_s = stale_frame_ms / 1000.0
        self._intervals: deque[float] = deque(maxlen=PERIODS_KEPT)
        self._last_arrival_s: float | None = None
        self._last_processed_s = -math.inf
        self.bursts = self.skipped = 0

    @property
    def measured_period_s(self) -> float:
        """The source's delivered frame period (the configured one until measured)."""
        if len(self._intervals) < 3:
            return self.period_s
        ordered = sorted(self._intervals)  # 15 values: cheaper than numpy's median
        return ordered[len(ordered) // 2]

    @property
    def stale_limit_s(self) -> float:
        return max(self.stale_s, STALE_PERIODS * self.measured_period_s)

    def classify(self, t_s: float) -> str:
        previous, self._last_arrival_s = self._last_arrival_s, t_s
        if previous is not None:
            interval = t_s - previous
            # the configured period until the source's is measured (3 intervals)
            burst = interval < BURST_FRACTION * self.measured_period_s
            self._intervals.append(interval)  # the median shrugs a burst's few off
            if burst:
                self.bursts += 1
                return "burst"
        # decimate only a source measured faster than the configured rate: at that rate, a
        # frame that comes soon after a late one is jitter, not a frame too many
        faster = self.measured_period_s < SKIP_FRACTION * self.period_s
        if faster and t_s - self._last_processed_s < SKIP_FRACTION * self.period_s:
            self.skipped += 1
            return "skip"
        self._last_processed_s = t_s
        return "process"

    def restart(self) -> None:
        """The next frame starts afresh (after a burst the processed stamp is unreliable)."""
        self._last_processed_s = -math.inf


class FrozenDetector:
    """``update(image, t_s, speed_m_s)`` -> True while the camera reads as frozen: unchanged
    for ``frozen_s`` of motion, then until the image changes (a vehicle that stopped because
    of it must not read the frozen image as fresh again). Each image is compared with the one
    that began the unchanged stretch, so a slow drift counts as change once it adds up."""

    def __init__(self, frozen_s: float) -> None:
        self.frozen_s = frozen_s
        self._reference: np.ndarray | None = None
        self._since_s = 0.0
        self.frozen = False

    @property
    def since_s(self) -> float:
        """When the current unchanged stretch began."""
        return self._since_s

    def update(self, image: np.ndarray, t_s: float, speed_m_s: float | None) -> bool:
        """``image``: (H, W) or (H, W, 3) uint8 (the loop hands in its grey working image)."""
        import cv2

        small = cv2.resize(image, SMALL_SIZE, interpolation=cv2.INTER_AREA)
        if float(cv2.meanStdDev(small)[1].mean()) < FEATURELESS_GREY:
            # a picture with nothing in it (black, covered, blown out) cannot tell frozen from
            # featureless: the control stage's low-confidence hold deals with it
            self._reference, self._since_s, self.frozen = None, t_s, False
            return False
        ref = self._reference
        moving = speed_m_s is not None and speed_m_s > MOVING_M_S
        changed = (
            ref is None
            or ref.shape != small.shape
            or cv2.norm(small, ref, cv2.NORM_L1) / small.size >= UNCHANGED_GREY
        )
        if changed:
            self._reference, self._since_s = small, t_s
            self.frozen = False
        elif not self.frozen and not moving:
            self._since_s = t_s  # a still image of a still vehicle: nothing to tell
        elif not self.frozen:
            self.frozen = t_s - self._since_s >= self.frozen_s
        return self.frozen  # once frozen, until the image changes
