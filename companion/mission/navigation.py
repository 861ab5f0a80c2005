"""Missions that go somewhere: fly to a target with avoidance, turn between legs, routes,
home, hold, and the events a script can follow (``m.fly_to(...)``, ``m.turn_to(...)``).

A leg first turns to face the target (hovering), then runs the avoidance loop with the leg's
line as its course: the frontal stage pulls the vehicle back to the line when the way is
clear (never toward a side read near, closed or blind), and the forward speed slows into
the target. It ends with a named reason (:class:`LegEnd`). Blocked for ``blocked_s``,
``when_blocked="hold"`` ends it ``blocked``; ``"turn"`` looks both ways (a quarter turn and
a slow parallax sidestep each side), turns to the more open side, flies a ``detour_m``
detour and goes on, at most ``max_turns`` times."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from beesight.companion.loop.avoidance import ExitReason
from beesight.companion.loop.guard import Phase
from beesight.companion.mission.course import GlobalTarget, Leg, Target, heading_error_rad
from beesight.companion.mission.leg_watch import LOOK_S, LegWatch, Look
from beesight.companion.mission.outcomes import (
    END_EVENTS,
    EventKind,
    LegEnd,
    LegResult,
    MissionEvent,
)
from beesight.control.types import Course, VelocitySetpoint

if TYPE_CHECKING:
    from beesight.companion.mission.host import MissionHost

YAW_RATE_MAX_RAD_S = math.radians(30.0)  # ArduCopter's default ATC_RATE_Y_MAX is far above
YAW_GAIN_PER_S = 1.5  # yaw rate per radian of heading error
YAW_TOLERANCE_RAD = math.radians(3.0)
MIN_OPEN_M = 1.5  # a look that finds the way free for less than this is no way


LOOP_ENDS = {
    ExitReason.DURATION: LegEnd.TIMEOUT,
    ExitReason.CAMERA_LOST: LegEnd.CAMERA_LOST,
    ExitReason.SIGNAL: LegEnd.STOPPED,
    ExitReason.LANDED: LegEnd.PILOT_TOOK_OVER,
    ExitReason.CONDITION: LegEnd.STOPPED,
    ExitReason.PILOT_TOOK_OVER: LegEnd.PILOT_TOOK_OVER,
    ExitReason.EXCEPTION: LegEnd.STOPPED,
}


class Navigator:
    """The verbs; ``m`` is the mission, through :class:`MissionHost`."""

    def __init__(self, mission: MissionHost) -> None:
        self.m = mission
        self.home_ne_m: tuple[float, float] | None = None
        self._deadline = math.inf
        self.targets: list[Target] = []  # every fly_to's target, in order
        self.legs: list[LegResult] = []  # and how each ended

    # ------------------------------------------------------------------ helpers
    def mark_home(self) -> None:
        """Home is where the vehicle is now (the mission calls it as it arms)."""
        self.home_ne_m = self.ne_m()

    def ne_m(self) -> tuple[float, float]:
        p = self.m.link.state.position_ned_m
        return (p[0], p[1])

    def emit(self, kind: EventKind, detail: str = "") -> None:
        ev = MissionEvent(kind, self.m.clock.now(), self.ne_m(), detail)
        self.m.emit(ev)

    def target(self, spec, radius_m: float) -> Target:
        if isinstance(spec, Target):
            return spec
        if isinstance(spec, GlobalTarget):
            fix = self.m.link.state.global_fix
            if fix is None:
                from beesight.companion.mission.errors import MissionError

                raise MissionError("fly_to a latitude/longitude: no GLOBAL_POSITION_INT yet")
            return spec.local(fix[0], fix[1], fix[2])
        north, east = spec
        return Target(float(north), float(east), radius_m)

    def _not_engaged(self) -> LegEnd | None:
        link, guard = self.m.link, self.m.guard
        guard.check()  # a stop request (a signal) ends every verb at once
        if link.heartbeat_age_s() > self.m.cfg.companion.link.heartbeat_timeout_s:
            return LegEnd.LINK_LOST
        if not guard.ours():
            return LegEnd.PILOT_TOOK_OVER
        if self.m.should_stop is not None and self.m.should_stop():
            return LegEnd.STOPPED
        return None

    def _result(self, end, target, t0, turns=0) -> LegResult:
        pos = self.ne_m()
        to_go = math.hypot(target.north_m - pos[0], target.east_m - pos[1]) if target else None
        if end in END_EVENTS:
            self.emit(END_EVENTS[end], target.label if target else "")
        return LegResult(end, target, pos, self.m.clock.now() - t0, to_go, turns)

    # ------------------------------------------------------------------ turns and holds
    def _hover(
        self,
        what: str,
        yaw_rate_rad_s: Callable[[], float],
        done: Callable[[], bool],
        timeout_s: float,
    ) -> LegEnd | None:
        """Hover in place, turning at ``yaw_rate_rad_s()``, until ``done()`` or the timeout;
        the end when the pilot took over (or the link or the harness ended it) meanwhile,
        with the stream silenced at once; else None."""
        stopped: list[LegEnd] = []

        def command() -> None:
            end = self._not_engaged()
            if end is not None:
                stopped.append(end)
                self.m.stream.set(None)
            else:
                rate = yaw_rate_rad_s()
                self.m.stream.set(VelocitySetpoint(0.0, 0.0, 0.0, rate, self.m.clock.now()))

        self.m.wait_for(
            what, lambda: bool(stopped) or done(), timeout_s, raise_on_timeout=False, every=command
        )
        return stopped[0] if stopped else None

    def turn_to(self, heading_deg: float, timeout_s: float = 30.0) -> LegResult:
        """Face ``heading_deg`` (0 north, 90 east), hovering in place."""
        t0 = self.m.clock.now()
        goal = math.radians(heading_deg)

        def error() -> float:
            return heading_error_rad(goal, self.m.link.state.yaw_rad)

        def rate() -> float:
            err = error()
            if abs(err) < YAW_TOLERANCE_RAD:
                return 0.0
            return max(-YAW_RATE_MAX_RAD_S, min(YAW_RATE_MAX_RAD_S, YAW_GAIN_PER_S * err))

        def facing() -> bool:
            return abs(error()) < YAW_TOLERANCE_RAD

        if not math.isfinite(heading_deg):
            raise ValueError(f"turn_to: heading must be finite, got {heading_deg!r}")
        with self.m.guard.phase_of(Phase.TURN):
            stopped = self._hover(f"turn to {heading_deg:g} deg", rate, facing, timeout_s)
        if stopped is not None:
            return self._result(stopped, None, t0)
        self.m.stream.set(VelocitySetpoint.stop(self.m.clock.now()))  # hold that heading
        if abs(error()) >= YAW_TOLERANCE_RAD:
            return self._result(LegEnd.TIMEOUT, None, t0)
        self.emit(EventKind.TURNED, f"{heading_deg:.0f} deg")
        return LegResult(LegEnd.TURNED, None, self.ne_m(), self.m.clock.now() - t0)

    def turn_by(self, degrees: float, timeout_s: float = 30.0) -> LegResult:
        """Turn by ``degrees`` (+ clockwise, to the right) from the current heading."""
        return self.turn_to(math.degrees(self.m.link.state.yaw_rad) + degrees, timeout_s)

    def hold(self, seconds: float) -> LegResult:
        """Hover in place (zero velocity) for ``seconds``."""
        t0 = self.m.clock.now()
        with self.m.guard.phase_of(Phase.HOLD):
            stopped = self._hover("hold", lambda: 0.0, lambda: False, seconds)
        if stopped is not None:
            return self._result(stopped, None, t0)
        return LegResult(LegEnd.HELD, None, self.ne_m(), self.m.clock.now() - t0)

    # ------------------------------------------------------------------ legs
    def _fly(self, leg: Leg, seconds: float, blocked_s: float, controller=None) -> LegEnd | None:
        """How the leg ended; None: it came level with the target without reaching it (a
        sidestep took it aside), so the target is to be faced again from there."""
        watch = LegWatch(self, leg, blocked_s)
        self.emit(EventKind.LEG_STARTED, leg.target.label)

        def course(st) -> Course:
            return leg.course((st.position_ned_m[0], st.position_ned_m[1]), st.yaw_rad)

        reason = self.m.avoid(
            seconds=max(0.0, seconds),
            until=watch.ended,
            listeners=(watch.on_frame,),
            course=course,
            controller=controller,
        )
        if watch.end is None and watch.passed:
            return None if self.m.clock.now() < self._deadline else LegEnd.TIMEOUT
        return watch.end or LOOP_ENDS[reason]

    def _look(self) -> float:
        from beesight.control.controller import AvoidanceController, build_evaluator

        cfg = self.m.cfg.control
        look = Look(
            AvoidanceController(cfg, build_evaluator(cfg)),
            cfg.frontal.remeasure_speed_m_s,
            self.m.clock.now(),
        )
        self.m.avoid(seconds=LOOK_S, controller=look, until=lambda: self._not_engaged() is not None)
        return look.open_m()

    def scan(self) -> int:
        """Look a quarter turn each way; +1 right, -1 left: the side read more open (the
        vehicle is left facing it); 0: neither is (left facing where it started)."""
        start_deg = math.degrees(self.m.link.state.yaw_rad)
        reads = {}
        for side in (-1, 1):
            if not self.turn_to(start_deg + 90.0 * side).ok:
                return 0
            reads[side] = self._look()
        best = 1 if reads[1] >= reads[-1] else -1
        self.emit(EventKind.SCANNED, f"left {reads[-1]:.1f} m, right {reads[1]:.1f} m")
        if reads[best] < MIN_OPEN_M:
            self.turn_to(start_deg)
            return 0
        if best == -1:
            self.turn_to(start_deg - 90.0)
        return best

    def fly_to(
        self,
        target,
        radius_m: float = 1.0,
        timeout_s: float = 120.0,
        when_blocked: str = "hold",
        face_target: bool = True,
        blocked_s: float = 3.0,
        detour_m: float = 4.0,
        max_turns: int = 3,
    ) -> LegResult:
        """Fly to ``target`` ((north, east) local metres, a :class:`Target` or a
        :class:`GlobalTarget`), arriving within ``radius_m``. ``face_target``: turn to its
        bearing first (else fly the current heading, the target still ending the leg)."""
        if when_blocked not in ("hold", "turn"):
            raise ValueError(f"when_blocked must be 'hold' or 'turn'; got {when_blocked!r}")
        tgt = self.target(target, radius_m)
        self.targets.append(tgt)
        with self.m.guard.phase_of(Phase.ROUTE):
            result = self._fly_to(
                tgt, timeout_s, when_blocked, face_target, blocked_s, detour_m, max_turns
            )
        self.legs.append(result)
        return result

    def _fly_to(
        self, tgt, timeout_s, when_blocked, face_target, blocked_s, detour_m, max_turns
    ) -> LegResult:
        t0 = self.m.clock.now()
        deadline = self._deadline = t0 + timeout_s
        turns = 0
        while True:
            end = self._not_engaged()
            if end is not None:
                return self._result(end, tgt, t0, turns)
            here = self.ne_m()
            if math.hypot(tgt.north_m - here[0], tgt.east_m - here[1]) <= tgt.radius_m:
                return self._result(LegEnd.ARRIVED, tgt, t0, turns)
            bearing = math.atan2(tgt.east_m - here[1], tgt.north_m - here[0])
            if face_target:
                turned = self.turn_to(
                    math.degrees(bearing), max(1.0, deadline - self.m.clock.now())
                )
                if not turned.ok:
                    return self._result(turned.end, tgt, t0, turns)
                leg = Leg(here, tgt)
            else:
                leg = Leg(here, tgt, self.m.link.state.yaw_rad)
            end = self._fly(leg, deadline - self.m.clock.now(), blocked_s)
            if end is None:
                face_target = True  # level with the target, beside it: face it from here
                continue
            if end is not LegEnd.BLOCKED or when_blocked == "hold" or turns >= max_turns:
                return self._result(end, tgt, t0, turns)
            turns += 1
            if self.scan() == 0:
                return self._result(LegEnd.BLOCKED, tgt, t0, turns)
            here, yaw = self.ne_m(), self.m.link.state.yaw_rad
            aside = Target(
                here[0] + detour_m * math.cos(yaw), here[1] + detour_m * math.sin(yaw), 0.5
            )
            end = self._fly(Leg(here, aside), deadline - self.m.clock.now(), blocked_s)
            if end not in (None, LegEnd.ARRIVED, LegEnd.BLOCKED):
                return self._result(end, tgt, t0, turns)

    def fly_route(self, targets, **kwargs) -> list[LegResult]:
        """``fly_to`` each target in turn; stops at the first leg that does not arrive."""
        results = []
        for t in targets:
            results.append(self.fly_to(t, **kwargs))
            if not results[-1].ok:
                break
        return results

    def return_home(self, **kwargs) -> LegResult:
        """``fly_to`` where the mission armed (the local origin if it never did here)."""
        home = self.home_ne_m or (0.0, 0.0)
        return self.fly_to(Target(home[0], home[1], kwargs.pop("radius_m", 1.0), "home"), **kwargs)


Callback = Callable[[MissionEvent], None]
