"""What the avoidance loop tells the rest: why it ended (:class:`ExitReason`) and each
processed frame (:class:`FrameEvent`, for logs, the mission's leg watch, the SITL's report)."""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from beesight.companion.loop.failsafe import Reason
from beesight.control.types import ControlDecision, FrontalEvidence, VelocitySetpoint
from beesight.vision.types import FlowField, RegionFlow


class ExitReason(enum.Enum):
    DURATION = "duration"
    CONDITION = "condition"
    SIGNAL = "signal"
    CAMERA_LOST = "camera_lost"
    LANDED = "landed"
    PILOT_TOOK_OVER = "pilot_took_over"
    EXCEPTION = "exception"


@dataclass(frozen=True)
class FrameEvent:
    """One processed frame as the loop saw it, for listeners (logs, the SITL's report).
    ``setpoint`` is what went out for it (None: nothing was sent); ``sent_s`` and
    ``capture_s`` are on the loop's clock; the vehicle's state is the autopilot's."""

    index: int
    capture_s: float
    sent_s: float
    region_flow: RegionFlow | None
    decision: ControlDecision
    setpoint: VelocitySetpoint | None
    reason: Reason
    mode: str
    latency_ms: float | None
    process_ms: float
    gray: np.ndarray | None = None  # the equalised frame the flow was measured on
    field: FlowField | None = None  # its flow vectors
    position_ned_m: tuple[float, float, float] | None = None  # the autopilot's (None: no fix)
    velocity_ned_m_s: tuple[float, float, float] | None = None
    yaw_rad: float | None = None
    phase: str = ""  # the frontal stage's (control.types.Phase), "" without one
    frontal: FrontalEvidence | None = None  # what that stage decided from (None: no stage)


FrameListener = Callable[[FrameEvent], None]
