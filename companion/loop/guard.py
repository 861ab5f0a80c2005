"""The vehicle guard: whether the vehicle is still the companion's to command, and the one
stop path every exit goes through.

- :meth:`VehicleGuard.ours` is the one predicate every command checks (the setpoint stream,
  each mission verb, the link's command gate): armed, in the mode the companion engaged
  (GUIDED / OFFBOARD), engaged by the companion or the pilot, and not since taken over.
- The pilot always wins: once the mode leaves the engaged one while the companion holds the
  vehicle, the takeover is latched for the run. Nothing that moves the vehicle or changes its
  mode is sent again (with ``reengage`` on, only a fresh transition into the engaged mode
  observed afterwards re-engages).
- :meth:`VehicleGuard.stop` is the stop path (an exception, a signal, a stale command, a lost
  camera, ``close()``): zero velocity at the stream rate for ``stop_hold_s``, then the
  configured hand-over (ArduCopter BRAKE then LOITER; PX4 AUTO.LOITER, its "Hold"), each
  mode change confirmed by COMMAND_ACK, the reason logged. A vehicle that is not ours gets
  nothing.

Why: ArduCopter flies a velocity target on for GUID_TIMEOUT (default 3 s, ArduCopter
Parameters.cpp ``GUID_TIMEOUT``) after the last setpoint, and accepts MAV_CMD_NAV_LAND from
any mode (GCS_Mavlink.cpp ``handle_command_nav_land``: ``set_mode(Mode::Number::LAND,
ModeReason::GCS_COMMAND)``), so silence or a late land after a takeover are unsafe.
"""

from __future__ import annotations

import contextlib
import enum
import logging
import math
import threading
from dataclasses import dataclass

from beesight.companion.loop.failsafe import DEGRADED_STOPS_S
from beesight.companion.mavlink.autopilot_state import AutopilotState
from beesight.companion.mavlink.modes import Autopilot, Mode
from beesight.config.errors import BeesightError
from beesight.control.types import VelocitySetpoint

log = logging.getLogger("beesight.guard")

ROUTINE_ENDS = ("close", "mission done", "duration", "condition")  # ends, not alarms
BRAKE_SETTLE_S = 2.0  # ArduCopter BRAKE: at most this long before LOITER takes over
STOPPED_M_S = 0.1


class StopRequested(BeesightError):  # noqa: N818 - a request, like KeyboardInterrupt
    """A signal (or the harness) asked the companion to stop; raised from a wait."""


class PilotTookOver(BeesightError):  # noqa: N818 - an event, named as the pilot says it
    """The pilot (or a ground station) changed the mode: the vehicle is no longer ours."""


class Phase(enum.Enum):
    STARTUP = "startup"
    TAKEOFF = "takeoff"
    HOVER = "hover"  # airborne between the mission's verbs
    AVOID = "avoid"
    TURN = "turn"
    HOLD = "hold"
    ROUTE = "route"
    LAND = "land"
    STOPPING = "stopping"
    DONE = "done"


@dataclass(frozen=True)
class SetpointLimits:
    """The largest values the companion ever sends (from ``[control]``); a setpoint beyond
    them, or not finite, is a bug upstream and becomes a stop at the send point."""

    horizontal_m_s: float
    vertical_m_s: float
    yaw_rate_rad_s: float

    def violation(self, sp: VelocitySetpoint) -> str | None:
        values = (sp.forward_m_s, sp.right_m_s, sp.down_m_s, sp.yaw_rate_rad_s)
        if not all(math.isfinite(v) for v in values):
            return f"not finite {values}"
        if math.hypot(sp.forward_m_s, sp.right_m_s) > self.horizontal_m_s + 1e-9:
            return f"horizontal {math.hypot(sp.forward_m_s, sp.right_m_s):.3g} m/s"
        if abs(sp.down_m_s) > self.vertical_m_s + 1e-9:
            return f"vertical {sp.down_m_s:.3g} m/s"
        if abs(sp.yaw_rate_rad_s) > self.yaw_rate_rad_s + 1e-9:
            return f"yaw rate {sp.yaw_rate_rad_s:.3g} rad/s"
        return None


def limits_from(cfg) -> SetpointLimits:
    """The send-point bounds for a :class:`BeesightConfig`: the fastest any stage may ask."""
    c, f = cfg.control.setpoint, cfg.control.frontal
    horizontal = max(
        math.hypot(c.max_forward_m_s, c.max_lateral_m_s),
        f.evade_speed_m_s,
        f.return_speed_m_s,
        f.retreat_speed_m_s,
    )
    vertical = max(cfg.control.altitude.max_vertical_m_s, 1.0)  # 1.0: PX4's climb
    return SetpointLimits(horizontal, vertical, math.radians(30.0) + 1e-6)


class VehicleGuard:
    """Who commands the vehicle, and how every exit stops it. ``link``: the MAVLink link
    (state, mode changes); ``stream``: the setpoint stream (set after construction)."""

    def __init__(self, link, failsafe_cfg, limits: SetpointLimits, require_transition=False):
        self.link = link
        self.cfg = failsafe_cfg
        self.limits = limits
        self.stream = None
        self.engaged = False  # the companion (or the pilot) engaged GUIDED/OFFBOARD for us
        self.took_over = False  # latched: the pilot changed the mode while we held it
        self.handed_over = False  # the stop path gave the vehicle to the autopilot
        self.stop_reason: str | None = None  # a signal's (or the harness's) request
        self.phase = Phase.STARTUP
        self.failed_in: Phase | None = None  # the phase an exception (a stop) left
        self.on_phase = None  # called with each new Phase (the CLI prints it)
        self._stopping = False
        # a start that found the previous run unfinished waits for a fresh engagement
        self._need_transition = require_transition
        self._was_engaged_mode: bool | None = None  # unknown before the first heartbeat
        self._engaging = False
        self._lock = threading.RLock()
        link.heartbeat_listeners.append(self.on_heartbeat)
        # the link's command gate and its waits' interruption are the guard's
        link.may_move = self.ours
        link.may_change_mode = lambda: not self.took_over
        link.interrupt = self.check

    # ------------------------------------------------------------ whose vehicle
    @property
    def state(self) -> AutopilotState:
        return self.link.state

    def ours(self) -> bool:
        st = self.state
        return (
            self.engaged
            and not self.took_over
            and not self.handed_over
            and st.armed
            and st.engaged_mode
            and self.heard_lately()
        )

    def heard_lately(self) -> bool:
        """The autopilot's state is recent enough to command on: heartbeats late by more
        than ``link_degraded_s`` plus the degraded stops mean silence (an autopilot that
        rebooted meanwhile must get nothing before it is heard again)."""
        age_s = self.link.clock.now() - self.state.last_heartbeat_s
        return age_s <= self.cfg.link_degraded_s + DEGRADED_STOPS_S

    @property
    def may_prestream(self) -> bool:
        """PX4 before the first engagement: zero velocity keeps OFFBOARD's proof of life
        (PX4 enters OFFBOARD only once setpoints stream), moving nothing."""
        return (
            self.state.kind is Autopilot.PX4
            and not self.took_over
            and not self.handed_over
            and not self._stopping
        )

    @property
    def zero_allowed(self) -> bool:
        """Whether a zero-velocity setpoint may fill the stream: not during an ArduCopter
        take-off, where a velocity target would take over from NAV_TAKEOFF's climb."""
        return not (self.phase is Phase.TAKEOFF and self.state.kind is Autopilot.ARDUPILOT)

    def engage_by_command(self) -> None:
        """The companion's own switch to GUIDED/OFFBOARD was accepted."""
        with self._lock:
            if self.took_over and not self.cfg.reengage:
                raise PilotTookOver("the pilot took over this run: not engaging again")
            self.engaged, self.took_over, self._need_transition = True, False, False
            self._engaging = True  # until a heartbeat shows the mode: the old one is no takeover

    def on_heartbeat(self, st: AutopilotState) -> None:
        """Each autopilot HEARTBEAT: latch a takeover, or an engagement by the pilot."""
        with self._lock:
            now_engaged = st.armed and st.engaged_mode
            entered = now_engaged and self._was_engaged_mode is False  # a switch seen
            self._was_engaged_mode = st.engaged_mode
            if self._engaging:
                self._engaging = not st.engaged_mode
                return
            if self.engaged and not self.took_over and not self.handed_over:
                if not st.engaged_mode and st.armed:
                    self.took_over = True
                    log.warning("pilot took over: mode %s; the companion commands no more", st.mode)
                return
            if self.took_over:
                if self.cfg.reengage and entered:
                    log.warning("re-engaged: the pilot set %s again", st.mode)
                    self.took_over = False
                return
            if not self.engaged and not self.handed_over and now_engaged:
                if self._need_transition and not entered:
                    return  # armed in GUIDED/OFFBOARD from before this start: not ours yet
                log.info("engaged by the pilot: armed in %s", st.mode)
                self.engaged, self._need_transition = True, False

    def require(self, what: str) -> None:
        """Raise unless the vehicle is ours (a verb about to command it)."""
        self.check()
        if self.took_over:
            raise PilotTookOver(f"{what}: the pilot took over (mode {self.state.mode})")
        if not self.ours():
            st = self.state
            raise PilotTookOver(
                f"{what}: the vehicle is not ours (mode {st.mode}, "
                f"{'armed' if st.armed else 'disarmed'})"
            )

    def release(self, why: str) -> None:
        """The companion itself gives the vehicle to another mode (land, a script's own
        mode change): from now on it is not ours, and that mode change is no takeover."""
        log.info("released: %s", why)
        self.handed_over = True

    # ------------------------------------------------------------ phases and signals
    @contextlib.contextmanager
    def phase_of(self, phase: Phase, unless: tuple[Phase, ...] = (), then: Phase | None = None):
        """``phase`` for the ``with`` block (kept as it is when it is one of ``unless``), then
        ``then`` (default: the phase before)."""
        if self.phase in unless:
            yield
            return
        previous = self.set_phase(phase)
        try:
            yield
        except BaseException:
            self.failed_in = self.failed_in or self.phase  # the stop path follows from here
            raise
        finally:
            if self.phase is phase:
                self.set_phase(then or previous)

    def set_phase(self, phase: Phase) -> Phase:
        previous, self.phase = self.phase, phase
        if phase is not previous:
            log.info("phase %s", phase.value)
            if self.on_phase is not None:
                self.on_phase(phase)
        return previous

    def request_stop(self, reason: str) -> None:
        """From a signal handler or the harness: every wait raises StopRequested from now."""
        if self.stop_reason is None:
            self.stop_reason = reason
            log.warning("stop requested: %s", reason)

    def check(self) -> None:
        """Raise StopRequested if a stop was asked for (not while stopping)."""
        if self.stop_reason is not None and not self._stopping:
            raise StopRequested(self.stop_reason)

    # ------------------------------------------------------------ the stop path
    def validated(self, sp: VelocitySetpoint) -> VelocitySetpoint:
        """``sp`` if finite and within the limits; else a stop, logged."""
        bad = self.limits.violation(sp)
        if bad is None:
            return sp
        log.error("setpoint refused at the send point (%s): zero velocity sent", bad)
        self.link.counters["setpoint_refused"] += 1
        return VelocitySetpoint.stop(sp.timestamp_s)

    def stop(self, reason: str, clock) -> None:
        """The stop path: idempotent, safe from any state; a vehicle not ours gets nothing."""
        with self._lock:
            if self._stopping or self.handed_over:
                return
            self._stopping = True
        was = self.failed_in or self.set_phase(Phase.STOPPING)
        self.set_phase(Phase.STOPPING)
        try:
            if not self.ours():
                st = self.state
                log.info(
                    "stop (%s): nothing sent, the vehicle is not ours (mode %s, %s%s)",
                    reason,
                    st.mode,
                    "armed" if st.armed else "disarmed",
                    ", pilot took over" if self.took_over else "",
                )
                if self.stream is not None:
                    self.stream.set(None)
                return
            hold_s = self.cfg.stop_hold_s
            if was is Phase.TAKEOFF and self.state.kind is Autopilot.ARDUPILOT:
                hold_s = 0.0  # an ArduCopter take-off is stopped by BRAKE, not by a velocity
            level = logging.INFO if reason in ROUTINE_ENDS else logging.WARNING
            log.log(level, "stopping (%s): zero velocity for %.2f s", reason, hold_s)
            self._try_statustext(f"stop: {reason}")
            self._hold_zero(clock, hold_s)
            self._hand_over(reason, clock)
        finally:
            self.set_phase(Phase.DONE)
            self._stopping = False

    def _hold_zero(self, clock, seconds: float) -> None:
        end = clock.now() + seconds
        self.stream.set(VelocitySetpoint.stop(clock.now()), send_now=True)
        while end - clock.now() > 1e-3 and self.ours():
            self.link.poll(block_s=min(0.05, end - clock.now()))
            self.stream.set(VelocitySetpoint.stop(clock.now()))  # the timer sends at rate

    def hand_over_modes(self) -> tuple[Mode, ...]:
        """The stop path's modes in turn (``stop_mode_*``; NONE: none, hold at zero)."""
        px4 = self.state.kind is Autopilot.PX4
        name = self.cfg.stop_mode_px4 if px4 else self.cfg.stop_mode_ardupilot
        if name == "NONE":
            return ()
        mode = Mode(name)
        return (Mode.BRAKE, Mode.LOITER) if mode is Mode.BRAKE else (mode,)

    def _hand_over(self, reason: str, clock) -> None:
        modes = self.hand_over_modes()
        if not modes:
            log.warning("stop (%s): holding at zero velocity in %s", reason, self.state.mode)
            return  # the stream keeps sending zero while the vehicle is ours
        for i, mode in enumerate(modes):
            if not self.state.armed or (i == 0 and not self.ours()):
                return
            if mode is Mode.LOITER and i > 0:
                self._await_stopped(clock, BRAKE_SETTLE_S)
            if i == 0:
                self.handed_over = True
                self.stream.set(None)
            try:
                result = self.link.set_mode(mode, wait=True)
            except BeesightError as exc:
                log.error("stop (%s): %s not confirmed: %s", reason, mode, exc)
                return
            if result == 0:
                level = logging.INFO if reason in ROUTINE_ENDS else logging.WARNING
                log.log(level, "stop (%s): handed over to %s", reason, mode)
            else:
                log.error("stop (%s): %s refused (MAV_RESULT %s)", reason, mode, result)

    def hand_over_now(self, mode: str, reason: str) -> None:
        """A single hand-over from the loop (the camera-lost action), confirmed by ACK."""
        self.handed_over = True  # before the switch: its heartbeat is no takeover
        try:
            result = self.link.set_mode(mode, wait=True)
            if result == 0:
                log.warning("%s: %s accepted", reason, mode)
            else:
                log.error("%s: %s refused (MAV_RESULT %s)", reason, mode, result)
        except BeesightError as exc:
            log.error("%s: %s not confirmed: %s", reason, mode, exc)

    def _await_stopped(self, clock, timeout_s: float) -> None:
        end = clock.now() + timeout_s
        while clock.now() < end:
            self.link.poll(block_s=0.05)
            v = self.state.velocity_ned_m_s
            if math.hypot(*v) < STOPPED_M_S:
                return

    def _try_statustext(self, text: str) -> None:  # a link gone is no reason to fail
        with contextlib.suppress(OSError):
            self.link.statustext(text)


__all__ = [
    "Phase",
    "PilotTookOver",
    "SetpointLimits",
    "StopRequested",
    "VehicleGuard",
    "limits_from",
]
