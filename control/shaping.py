"""Pure shaping steps from fuzzy outputs to a bounded body-frame velocity."""

from __future__ import annotations

import math

from beesight.control.config import AltitudeConfig, LowConfidenceConfig, SetpointConfig
from beesight.control.types import Guard
from beesight.vision.types import RegionFlow


def clamp(value: float, limit: float) -> float:
    return -limit if value < -limit else limit if value > limit else value


def guard_for(rf: RegionFlow | None, cfg: LowConfidenceConfig) -> Guard:
    """Which low-confidence rule applies to this frame's flow."""
    if rf is None:
        return Guard.NO_FLOW_YET
    thr = cfg.threshold
    left, mid, right = (
        rf.left.confidence < thr,
        rf.middle.confidence < thr,
        rf.right.confidence < thr,
    )
    if left and mid and right:
        return Guard.BLIND_FRAME
    if left and right:
        return Guard.BLIND_SIDES
    if left:
        return Guard.BLIND_LEFT
    if right:
        return Guard.BLIND_RIGHT
    if mid:
        return Guard.BLIND_AHEAD
    return Guard.NORMAL


def apply_guard(
    forward_m_s: float, right_m_s: float, guard: Guard, cfg: LowConfidenceConfig
) -> tuple[float, float]:
    """Velocity after the low-confidence policy."""
    if guard is Guard.NORMAL:
        return forward_m_s, right_m_s
    if guard in (Guard.NO_FLOW_YET, Guard.BLIND_FRAME):
        return 0.0, 0.0
    if guard is Guard.BLIND_SIDES:
        crawl = cfg.crawl_m_s if cfg.both_sides_action == "crawl" else 0.0
        return min(forward_m_s, crawl), 0.0
    forward = min(forward_m_s, cfg.crawl_m_s)
    # a side that cannot be seen is most often a surface too close or too plain to track:
    # never move towards it, and ease away from it at least at the crawl speed
    if guard is Guard.BLIND_LEFT:
        return forward, max(cfg.crawl_m_s, right_m_s)
    if guard is Guard.BLIND_RIGHT:
        return forward, min(-cfg.crawl_m_s, right_m_s)
    return forward, right_m_s


def denormalise(angle: float, speed: float, cfg: SetpointConfig) -> tuple[float, float]:
    """The paper's weight factors: (forward m/s, right m/s), bounded."""
    forward = min(cfg.max_forward_m_s, max(0.0, speed * cfg.forward_weight_m_s))
    right = clamp(angle * cfg.lateral_weight_m_s, cfg.max_lateral_m_s)
    return forward, right


def stopping_speed_m_s(distance_m: float, braking_m_s2: float, reaction_s: float) -> float:
    """The highest speed from which reacting for ``reaction_s`` and then braking at
    ``braking_m_s2`` stops within ``distance_m`` (0 when there is no room)."""
    if distance_m <= 0.0:
        return 0.0
    bt = braking_m_s2 * reaction_s
    return -bt + math.sqrt(bt * bt + 2.0 * braking_m_s2 * distance_m)


def slew(previous: float, target: float, max_rate: float, dt_s: float) -> float:
    step = max_rate * dt_s
    return previous + clamp(target - previous, step)


def lowpass(previous: float, target: float, time_constant_s: float, dt_s: float) -> float:
    if time_constant_s <= 0.0:
        return target
    a = 1.0 - math.exp(-dt_s / time_constant_s)
    return previous + a * (target - previous)


def altitude_down_m_s(height_m: float | None, cfg: AltitudeConfig) -> float:
    """Down velocity holding ``target_height_m``; 0 when off or the height is unknown."""
    if not cfg.enabled or height_m is None or not math.isfinite(height_m):
        return 0.0
    return clamp(cfg.gain_per_s * (height_m - cfg.target_height_m), cfg.max_vertical_m_s)


class Streak:
    """Whether the same non-empty observation came ``frames`` frames running (one noisy frame
    is not a threat)."""

    def __init__(self, frames: int = 2) -> None:
        self.frames = frames
        self._last: object = None
        self._count = 0

    def __call__(self, seen: object) -> bool:
        self._count = self._count + 1 if seen and seen == self._last else (1 if seen else 0)
        self._last = seen
        return self._count >= self.frames


class MedianRate:
    """A time to contact over the last ``frames`` frames: the inverse of the median of their
    rates (1/s; a frame with nothing timed, or not watched, counts 0). One frame's reading is
    noisy by a factor of two (`dynamic`'s crate 2.5, 4.1, 2.5 s frame to frame); the median
    of three needs two of them near, in any order (two frames running lost it, the reading
    breaking every other frame while the crate came on)."""

    def __init__(self, frames: int = 3) -> None:
        self._rates = [0.0] * frames

    def __call__(self, time_s: float) -> float:
        rate = 1.0 / time_s if 0.0 < time_s < math.inf else 0.0
        self._rates = [*self._rates[1:], rate]
        median = sorted(self._rates)[len(self._rates) // 2]
        return 1.0 / median if median > 0.0 else math.inf


class Evidence:
    """Whether few samples a frame add up, over frames, to ``threshold``: a leaky sum (each
    frame keeps ``keep`` of the last), above the threshold two frames running. A person a few
    metres off covers one column of the flow grid (1-3 samples); one noisy sample now and then
    never adds up."""

    def __init__(self, threshold: float, keep: float = 0.6) -> None:
        self.threshold, self.keep = threshold, keep
        self._sum = 0.0
        self._streak = Streak()

    def __call__(self, samples: int) -> bool:
        self._sum = self._sum * self.keep + samples
        return self._streak(samples > 0 and self._sum >= self.threshold)
