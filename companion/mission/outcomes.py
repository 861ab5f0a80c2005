"""What a mission's steps come to: how each ended (:class:`LegResult`) and the events a
script can follow (:class:`MissionEvent`)."""

from __future__ import annotations

import enum
from dataclasses import dataclass

from beesight.companion.mission.course import Target


class LegEnd(enum.Enum):
    ARRIVED = "arrived"
    TURNED = "turned"  # a turn (turn_to / turn_by) completed
    HELD = "held"  # hold(seconds) completed
    BLOCKED = "blocked"
    TIMEOUT = "timeout"
    PILOT_TOOK_OVER = "pilot_took_over"
    LINK_LOST = "link_lost"
    CAMERA_LOST = "camera_lost"
    STOPPED = "stopped"  # a signal, or the harness ended the flight


OK = (LegEnd.ARRIVED, LegEnd.TURNED, LegEnd.HELD)


@dataclass(frozen=True)
class LegResult:
    end: LegEnd
    target: Target | None
    position_ne_m: tuple[float, float]
    duration_s: float
    to_go_m: float | None = None
    turns: int = 0

    @property
    def ok(self) -> bool:
        return self.end in OK


class EventKind(enum.Enum):
    ENGAGED = "engaged"
    LEG_STARTED = "leg_started"
    HELD = "held"  # stopped short of something ahead, re-measuring
    BLOCKED = "blocked"
    SCANNED = "scanned"
    TURNED = "turned"
    ARRIVED = "arrived"
    PILOT_TOOK_OVER = "pilot_took_over"
    LINK_LOST = "link_lost"
    CAMERA_LOST = "camera_lost"
    TIMEOUT = "timeout"


@dataclass(frozen=True)
class MissionEvent:
    kind: EventKind
    time_s: float
    position_ne_m: tuple[float, float]
    detail: str = ""


END_EVENTS = {
    LegEnd.ARRIVED: EventKind.ARRIVED,
    LegEnd.BLOCKED: EventKind.BLOCKED,
    LegEnd.TIMEOUT: EventKind.TIMEOUT,
    LegEnd.PILOT_TOOK_OVER: EventKind.PILOT_TOOK_OVER,
    LegEnd.LINK_LOST: EventKind.LINK_LOST,
    LegEnd.CAMERA_LOST: EventKind.CAMERA_LOST,
}
