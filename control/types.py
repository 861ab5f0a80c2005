"""Values the control stage produces."""

from __future__ import annotations

import enum
from dataclasses import dataclass


@dataclass(frozen=True)
class VelocitySetpoint:
    """Body-frame velocity command (FRD: forward, right, down) with a yaw rate.

    The vehicle sidesteps instead of turning (the paper's omni-directional assumption), so
    ``yaw_rate_rad_s`` is 0 from the avoidance controller.
    """

    forward_m_s: float
    right_m_s: float
    down_m_s: float
    yaw_rate_rad_s: float
    timestamp_s: float

    @classmethod
    def stop(cls, timestamp_s: float) -> VelocitySetpoint:
        return cls(0.0, 0.0, 0.0, 0.0, timestamp_s)


@dataclass(frozen=True)
class FuzzyOutput:
    """Crisp outputs of a fuzzy model, normalised: ``angle`` in [-1, 1] (positive = move
    right), ``speed`` in [0, 1]. ``*_fired`` is False where no rule fired and the output took
    its configured default."""

    angle: float
    speed: float
    angle_fired: bool
    speed_fired: bool


@dataclass(frozen=True)
class FrontalEvidence:
    """What the frontal stage (control.frontal) decided one frame from, for the per-frame log
    (a flight replayed, a wrong decision explained). ``ahead_m``: how deep the nearest surface
    in the swept band is (the depth profile's; inf: none seen); ``looming_s`` the time to
    contact it reads (the median of three frames; inf: nothing comes, or it is not watched);
    the mover flags as its rules read them (``moving_side``: -1 left, +1 right, 0 none);
    ``map_*_m`` how far the vehicle's disc can move that way in the obstacle map
    (control.map_check; forward counts a mover's lane, the sides only surfaces; at most the
    map's check range, inf before it has measured)."""

    ahead_m: float
    looming_s: float
    moving_ahead: int
    moving_side: int
    moving_inward: int
    map_forward_m: float
    map_left_m: float
    map_right_m: float


class Guard(enum.Enum):
    """Why the setpoint is what it is, beyond the fuzzy rules."""

    NORMAL = "normal"
    NO_FLOW_YET = "no_flow_yet"
    BLIND_LEFT = "blind_left"  # no texture on the left: crawl, ease away to the right
    BLIND_RIGHT = "blind_right"
    BLIND_AHEAD = "blind_ahead"
    BLIND_SIDES = "blind_sides"  # both sides: the both-blind action
    BLIND_FRAME = "blind_frame"  # the whole frame: hold
    BRAKING_AHEAD = "braking_ahead"  # a surface ahead: forward speed capped to stop short
    EVADING_AHEAD = "evading_ahead"  # a surface in the path: sidestepping toward a clear way
    REMEASURING = "remeasuring"  # held short: a slow sidestep re-measures it by parallax
    BLOCKED_AHEAD = "blocked_ahead"  # boxed in (ahead and both sides): held
    RETREATING = "retreating"  # something coming and no side free: backing away the way it came

    def blind_toward(self, direction: float) -> bool:
        """Whether moving sideways in ``direction`` (+ right) goes toward a side that cannot
        be seen (the low-confidence guards)."""
        if direction > 0:
            return self in (Guard.BLIND_RIGHT, Guard.BLIND_SIDES, Guard.BLIND_FRAME)
        if direction < 0:
            return self in (Guard.BLIND_LEFT, Guard.BLIND_SIDES, Guard.BLIND_FRAME)
        return False


class Phase(enum.Enum):
    """Where the frontal stage is in handling what is ahead (control.frontal)."""

    CLEAR = "clear"
    BRAKING = "braking"
    EVADING = "evading"
    REMEASURING = "remeasuring"
    RETURNING = "returning"
    RETREATING = "retreating"
    BLOCKED = "blocked"


@dataclass(frozen=True)
class Pose:
    """Where the vehicle is in the odometry frame (the autopilot's LOCAL_POSITION_NED origin):
    north and east in metres, heading from north in radians."""

    north_m: float
    east_m: float
    yaw_rad: float


@dataclass(frozen=True)
class Course:
    """A mission's leg as the controller reads it each frame (see companion.course): how far
    right of the leg's line the vehicle is, along its own right axis, and how far ahead the
    target still is, in metres."""

    offset_right_m: float
    to_go_m: float


@dataclass(frozen=True)
class ControlDecision:
    setpoint: VelocitySetpoint
    fuzzy: FuzzyOutput | None
    guard: Guard
