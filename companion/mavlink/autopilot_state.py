"""What the companion knows of the autopilot (ArduPilot or PX4): its kind, mode, arming,
position and attitude, and the body rates by its own clock. Pure: the link fills it from the
messages it parses.

Times: the autopilot stamps ATTITUDE with its ``time_boot_ms``. The link maps that onto its
own clock (the offset is the smallest arrival-minus-boot time seen, i.e. the least-delayed
message, allowed to drift 100 ppm; a boot time that goes back means the autopilot rebooted
and restarts the mapping), so the loop can average the body rates over exactly the interval
between two frames.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from beesight.companion.mavlink.modes import ENGAGED_MODES, Autopilot, mode_name
from beesight.vision.frames import rotation_world_from_body
from beesight.vision.types import BodyRates

RATE_HISTORY = 400  # ATTITUDE samples kept: 8 s at 50 Hz
BOOT_DRIFT_PER_S = 1e-4  # how fast the boot-time offset may grow (clock drift, 100 ppm)


def _stamp(history: deque, boot_s: float, values) -> None:
    """Append ``values`` at autopilot time ``boot_s``; time going back (the autopilot rebooted,
    or a reordered message) starts the history afresh."""
    if history and boot_s < history[-1][0]:
        history.clear()
    history.append((boot_s, *values))


def mean_over_interval(samples, t0: float, t1: float) -> tuple[float, float, float]:
    """Time-mean of piecewise-linear samples ``(t, a, b, c)`` (ascending t) over [t0, t1],
    holding the first and last values beyond the samples. Pure; walks only the samples at
    and after the interval's start, from the newest end (a frame interval is ~5 of them)."""
    inside = []  # samples within (t0, t1), newest first, and the ones that bracket it
    after = before = None
    for p in reversed(samples):
        if p[0] >= t1:
            after = p
        elif p[0] > t0:
            inside.append(p)
        else:
            before = p
            break
    inside.reverse()
    first = before or (inside[0] if inside else after)
    last = after or (inside[-1] if inside else before)
    pts = [(t0, *_lerp(before, inside[0] if inside else after, t0, first))]
    pts += inside
    pts.append((t1, *_lerp(inside[-1] if inside else before, after, t1, last)))
    acc0 = acc1 = acc2 = 0.0
    for (ta, a0, a1, a2), (tb, b0, b1, b2) in zip(pts, pts[1:], strict=False):
        half_dt = 0.5 * (tb - ta)
        acc0 += (a0 + b0) * half_dt
        acc1 += (a1 + b1) * half_dt
        acc2 += (a2 + b2) * half_dt
    span = t1 - t0
    return acc0 / span, acc1 / span, acc2 / span


def _lerp(a, b, t: float, fallback) -> tuple[float, float, float]:
    """The value at t between samples a and b (either may be None: hold the other)."""
    if a is None or b is None or b[0] <= a[0]:
        p = a or b or fallback
        return p[1], p[2], p[3]
    w = (t - a[0]) / (b[0] - a[0])
    return a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2]), a[3] + w * (b[3] - a[3])


@dataclass
class AutopilotState:
    kind: Autopilot = Autopilot.OTHER
    custom_mode: int = -1
    mode: str = "UNKNOWN"
    armed: bool = False
    last_heartbeat_s: float = -math.inf
    last_position_s: float = -math.inf
    last_attitude_s: float = -math.inf
    height_m: float | None = None
    position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rates: BodyRates | None = None  # the latest ATTITUDE's
    # ATTITUDE rates by autopilot boot time, for the mean over a frame interval
    rate_history: deque = field(default_factory=lambda: deque(maxlen=RATE_HISTORY))
    # LOCAL_POSITION_NED velocities by autopilot boot time, for the mean over a frame interval
    velocity_history: deque = field(default_factory=lambda: deque(maxlen=RATE_HISTORY))
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    # the latest GLOBAL_POSITION_INT fix and the local position at that moment (a mission's
    # latitude/longitude targets are placed in the local frame from it); None before one
    global_fix: tuple[float, float, tuple[float, float]] | None = None
    statustexts: list[str] = field(default_factory=list)

    def on_heartbeat(self, kind: Autopilot, custom_mode: int, armed: bool, now_s: float) -> None:
        """The autopilot's HEARTBEAT: its kind, mode (named for that kind) and arming."""
        self.kind, self.custom_mode, self.armed = kind, custom_mode, armed
        self.mode = mode_name(kind, custom_mode)
        self.last_heartbeat_s = now_s

    def on_attitude(
        self,
        boot_s: float,
        attitude_rad: tuple[float, float, float],
        rates_rad_s: tuple[float, float, float],
        now_s: float,
    ) -> bool:
        """An ATTITUDE (roll, pitch, yaw and their rates) at autopilot time ``boot_s``; False
        (and nothing kept) when a rate is not finite."""
        if not math.isfinite(sum(rates_rad_s)):
            return False
        self.last_attitude_s = now_s
        self.add_rates(boot_s, BodyRates(*rates_rad_s))
        self.roll_rad, self.pitch_rad, self.yaw_rad = attitude_rad
        return True

    def on_local_position(
        self,
        position_ned_m: tuple[float, float, float],
        velocity_ned_m_s: tuple[float, float, float],
        now_s: float,
        boot_s: float | None = None,
    ) -> None:
        """A LOCAL_POSITION_NED estimate (ignored unless the height and velocity are finite),
        stamped ``boot_s`` in autopilot time (its ``time_boot_ms``) when known."""
        if all(math.isfinite(v) for v in (position_ned_m[2], *velocity_ned_m_s)):
            self.height_m = -position_ned_m[2]
            self.position_ned_m = position_ned_m
            self.velocity_ned_m_s = velocity_ned_m_s
            self.last_position_s = now_s
            if boot_s is not None:
                _stamp(self.velocity_history, boot_s, velocity_ned_m_s)

    def on_global_position(self, lat_deg: float, lon_deg: float) -> None:
        """A GLOBAL_POSITION_INT fix, kept with the local position at that moment."""
        self.global_fix = (lat_deg, lon_deg, (self.position_ned_m[0], self.position_ned_m[1]))

    def on_statustext(self, text: str) -> None:
        self.statustexts.append(text)
        del self.statustexts[:-20]

    def add_rates(self, boot_s: float, rates: BodyRates) -> None:
        """An ATTITUDE message's rates at autopilot time ``boot_s``."""
        self.rates = rates
        _stamp(self.rate_history, boot_s, (rates.roll_rad_s, rates.pitch_rad_s, rates.yaw_rad_s))

    def mean_rates(self, t0_boot_s: float, t1_boot_s: float) -> BodyRates | None:
        """The mean body rates over the autopilot-time interval [t0, t1]: the time integral of
        the ATTITUDE rates (linear between samples, held beyond the first and last) over its
        length. The latest rates when the interval is empty; None before any ATTITUDE."""
        if not self.rate_history:
            return self.rates
        if t1_boot_s <= t0_boot_s:
            return self.rates
        return BodyRates(*mean_over_interval(self.rate_history, t0_boot_s, t1_boot_s))

    def body_velocity_m_s(
        self, t0_boot_s: float | None = None, t1_boot_s: float | None = None
    ) -> tuple[float, float, float]:
        """The NED velocity estimate in the body frame (FRD), from the latest attitude: the
        mean over the autopilot-time interval [t0, t1] when given (the interval a frame's flow
        measures: braking at 1 m/s^2, the latest velocity is ~0.1 m/s below the mean over the
        last frame, which reads everything ahead ~15% nearer at 0.5 m/s), else the latest."""
        v = self.velocity_ned_m_s
        if (
            t0_boot_s is not None
            and t1_boot_s is not None
            and t1_boot_s > t0_boot_s
            and self.velocity_history
        ):
            v = mean_over_interval(self.velocity_history, t0_boot_s, t1_boot_s)
        r = rotation_world_from_body(self.roll_rad, self.pitch_rad, self.yaw_rad)
        fwd, right, down = r.T @ v
        return float(fwd), float(right), float(down)

    @property
    def engaged_mode(self) -> bool:
        """In the mode where the companion may command: GUIDED or OFFBOARD."""
        return self.mode in ENGAGED_MODES


class BootTime:
    """Maps the autopilot's boot time onto the local clock (see the module docstring)."""

    def __init__(self) -> None:
        self.offset_s: float | None = None  # local - boot
        self._last_local_s = 0.0
        self._last_boot_s = -math.inf
        self.reboots = 0

    def observe(self, boot_s: float, local_s: float) -> None:
        if boot_s + 1.0 < self._last_boot_s:
            self.offset_s = None
            self.reboots += 1
        offset = local_s - boot_s
        if self.offset_s is None:
            self.offset_s = offset
        else:
            drift = BOOT_DRIFT_PER_S * max(0.0, local_s - self._last_local_s)
            self.offset_s = min(offset, self.offset_s + drift)
        self._last_local_s, self._last_boot_s = local_s, boot_s

    def to_boot_s(self, local_s: float) -> float | None:
        return None if self.offset_s is None else local_s - self.offset_s
