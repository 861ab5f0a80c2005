"""What a mission's parts (its legs, take-off, landing) use of the mission: a small protocol,
so none of them reaches into the mission's own state."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from beesight.companion.clock import Clock
from beesight.companion.config import BeesightConfig
from beesight.companion.loop.avoidance import AvoidanceLoop, ExitReason
from beesight.companion.loop.guard import VehicleGuard
from beesight.companion.loop.stream import SetpointStream
from beesight.companion.mavlink.link import MavlinkLink
from beesight.companion.mission.outcomes import LegResult, MissionEvent


class MissionHost(Protocol):
    """What the legs use of the mission (:class:`companion.mission.Mission`), and nothing
    else: the link, clock, guard, stream and config it owns, its loop, its waits, its events."""

    cfg: BeesightConfig
    clock: Clock
    link: MavlinkLink
    guard: VehicleGuard
    stream: SetpointStream
    loop: AvoidanceLoop | None
    should_stop: Callable[[], bool] | None

    def avoid(
        self, seconds=None, until=None, record=None, listeners=(), controller=None, course=None
    ) -> ExitReason: ...

    def wait_for(self, what: str, cond: Callable[[], bool], timeout_s: float, **kw) -> None: ...

    def emit(self, event: MissionEvent) -> None: ...

    def fly_to(self, target, **kwargs) -> LegResult: ...

    def turn_to(self, heading_deg: float, timeout_s: float = 30.0) -> LegResult: ...
