"""How a benchmark flight ended (:class:`FlightOutcome`), classified once, in the worker that
flew it, from the flight's typed records: exactly one per flight."""

from __future__ import annotations

import enum

from beesight.companion.mission.outcomes import LegEnd
from beesight.sitl.flights.metrics import FlightMetrics
from beesight.sitl.flights.monitor import FlightEnd
from beesight.sitl.flights.records import MissionRecord

HELD_MEAN_SPEED_M_S = 0.05  # a flight that timed out at this mean speed held still throughout


class FlightOutcome(enum.Enum):
    """A collision (whatever else), the goal (or every leg) reached, held or blocked (short
    of what is ahead, or still all flight because it could not see), or the time up (or the
    companion ended) without the goal. The values are the summary's column names."""

    COLLISION = "collision"
    SUCCESS = "success"
    HELD_BLOCKED = "held_blocked"
    TIMEOUT = "timeout"

    @property
    def words(self) -> str:
        return _WORDS[self]

    @property
    def colour(self) -> str:
        return _COLOURS[self]


_WORDS = {
    FlightOutcome.COLLISION: "collided",
    FlightOutcome.SUCCESS: "reached the goal",
    FlightOutcome.HELD_BLOCKED: "held (boxed in)",
    FlightOutcome.TIMEOUT: "time up",
}
_COLOURS = {
    FlightOutcome.COLLISION: "#d50000",
    FlightOutcome.SUCCESS: "#2e7d32",
    FlightOutcome.HELD_BLOCKED: "#f9a825",
    FlightOutcome.TIMEOUT: "#90a4ae",
}


def classify(metrics: FlightMetrics, mission: MissionRecord | None = None) -> FlightOutcome:
    """A mission flight succeeds when every leg arrived; a plain one at the world's goal."""
    if metrics.collided:
        return FlightOutcome.COLLISION
    end = FlightEnd(metrics.exit_reason)
    if mission is not None:
        if end is FlightEnd.MISSION_COMPLETE:
            return FlightOutcome.SUCCESS
        last = mission.legs[-1].end if mission.legs else None
        return FlightOutcome.HELD_BLOCKED if last is LegEnd.BLOCKED else FlightOutcome.TIMEOUT
    if metrics.goal_reached:
        return FlightOutcome.SUCCESS
    if end is FlightEnd.BLOCKED:
        return FlightOutcome.HELD_BLOCKED
    if end is FlightEnd.TIMEOUT and metrics.mean_speed_m_s < HELD_MEAN_SPEED_M_S:
        return FlightOutcome.HELD_BLOCKED  # it could not see and held (a blank or dark world)
    return FlightOutcome.TIMEOUT
