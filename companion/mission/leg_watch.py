"""What watches a mission leg while the avoidance loop flies it (:class:`LegWatch`: how the
leg stands frame by frame, and its events) and the control stage of a look
(:class:`Look`: a slow sidestep each way that measures what is ahead by parallax)."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

from beesight.companion.loop.events import FrameEvent
from beesight.companion.loop.failsafe import Reason
from beesight.companion.mission.course import Leg
from beesight.companion.mission.outcomes import EventKind, LegEnd
from beesight.control.types import ControlDecision, Course, Guard

if TYPE_CHECKING:
    from beesight.companion.mission.navigation import Navigator

LOOK_S = 2.4  # a look: a slow sidestep right, then back left, this long in all


class LegWatch:
    """A listener on the leg's loop: how the leg stands, frame by frame, and its events."""

    def __init__(self, nav: Navigator, leg: Leg, blocked_s: float) -> None:
        self.nav, self.leg, self.blocked_s = nav, leg, blocked_s
        self.end: LegEnd | None = None
        self.passed = False  # level with the target, beside it: to face it again from here
        self.engaged = False
        self._blocked_since: float | None = None
        self._held = False

    def on_frame(self, ev: FrameEvent) -> None:
        g = ev.decision.guard
        if ev.reason is Reason.ENGAGED and not self.engaged:
            self.engaged = True
            self.nav.emit(EventKind.ENGAGED, ev.reason.value)
        held = g in (Guard.REMEASURING, Guard.BLOCKED_AHEAD) or (
            g is Guard.BRAKING_AHEAD and ev.decision.setpoint.forward_m_s == 0.0
        )
        if held and not self._held:
            self.nav.emit(EventKind.HELD, g.value)
        self._held = held
        if g is Guard.BLOCKED_AHEAD:
            if self._blocked_since is None:
                self._blocked_since = ev.capture_s
        else:
            self._blocked_since = None
        if self._blocked_since is not None and ev.capture_s - self._blocked_since >= (
            self.blocked_s
        ):
            self.end = self.end or LegEnd.BLOCKED

    def ended(self) -> bool:
        m = self.nav.m
        if self.end is None and m.should_stop is not None and m.should_stop():
            self.end = LegEnd.STOPPED
        here = self.nav.ne_m()
        if self.end is None and self.leg.arrived(here):
            self.end = LegEnd.ARRIVED
        if self.end is None and self.leg.along_to_go_m(here) <= 0.0:
            self.passed = True
        loop = m.loop
        if self.end is None and loop is not None:
            r = loop.assessment.reason
            if self.engaged and r in (Reason.NOT_GUIDED, Reason.NOT_ARMED, Reason.PILOT_TOOK_OVER):
                self.end = LegEnd.PILOT_TOOK_OVER
            elif r is Reason.LINK_LOST:
                self.end = LegEnd.LINK_LOST
        return self.end is not None or self.passed


class Look:
    """The control stage during a look: the configured controller observes (its frontal
    stage measures what is ahead by the parallax of the sidestep), while the command is a
    slow sidestep right and then back left, never into a side closed beside the vehicle."""

    def __init__(self, inner, speed_m_s: float, t0_s: float) -> None:
        self.inner, self.speed_m_s, self.t0_s = inner, speed_m_s, t0_s
        self.middle: list[float] = []

    @property
    def frontal(self):
        return self.inner.frontal

    def reset(self) -> None:
        self.inner.reset()

    def step(self, rf, timestamp_s, height_m=None, course: Course | None = None, pose=None):
        d = self.inner.step(rf, timestamp_s, height_m, pose=pose)
        if rf is not None:
            self.middle.append(rf.middle.scaled)
        right = self.speed_m_s if timestamp_s - self.t0_s < LOOK_S / 2 else -self.speed_m_s
        frontal = self.inner.frontal
        if self.inner.cfg.frontal.enabled:
            if frontal.beside.side_closed(
                1 if right > 0 else -1, self.inner.cfg.frontal.path_half_width_m
            ):
                right = 0.0
            _, right, _ = frontal.check.bound(0.0, right, d.guard)  # the map's say
        sp = replace(d.setpoint, forward_m_s=0.0, right_m_s=right, yaw_rate_rad_s=0.0)
        return ControlDecision(sp, d.fuzzy, d.guard)

    def open_m(self) -> float:
        """How far the way ahead reads free (the frontal stage's nearest surface in the path;
        without it, a proxy from the middle region's flow: lower is farther)."""
        if self.inner.cfg.frontal.enabled:
            return self.inner.frontal.ahead_m
        mean = sum(self.middle) / len(self.middle) if self.middle else 10.0
        return 10.0 - mean
