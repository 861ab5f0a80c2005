"""The setpoint stream: SET_POSITION_TARGET_LOCAL_NED at a fixed rate from a timer of the
clock's, independent of frames, model compilation, waits and camera start-up (as MAVSDK's
offboard plugin re-sends its last setpoint from a call-every at 20 Hz, so PX4's offboard
proof of life never lapses while the application is busy).

``command`` is what the companion commands now; its owner (the loop, a climb, a turn)
refreshes it. Each period the timer sends, by the vehicle guard (:mod:`companion.loop.guard`):

- the vehicle ours, the command fresh (refreshed within 1.5 periods): the command;
- the vehicle ours, the command stale or None: zero velocity, to ArduPilot too (ArduCopter
  would fly the last target on for GUID_TIMEOUT); stale for ``stall_handover_s``: the stop
  path's hand-over, so a hung loop never leaves the vehicle in GUIDED/OFFBOARD for long;
- PX4 before the first engagement: zero velocity (OFFBOARD needs a stream to switch into);
- otherwise (not ours: disarmed, taken over, handed over): nothing.

Every setpoint is checked at the send point (finite, within ``[control]``'s limits); a bad
one goes out as a stop and is logged.
"""

from __future__ import annotations

import logging
import math
import threading

from beesight.companion.clock import Clock, Timer
from beesight.companion.loop.guard import VehicleGuard
from beesight.companion.mavlink.link import MavlinkLink
from beesight.companion.mavlink.modes import Autopilot
from beesight.control.types import VelocitySetpoint

COMMAND_TTL_PERIODS = 1.5
log = logging.getLogger("beesight.stream")


class SetpointStream:
    def __init__(
        self, link: MavlinkLink, rate_hz: float, clock: Clock, guard: VehicleGuard | None = None
    ) -> None:
        self.link = link
        self.guard = guard
        self.stall_handover_s = guard.cfg.stall_handover_s if guard is not None else math.inf
        self._sent_zero = False
        self.clock = clock
        self.period_s = 1.0 / rate_hz
        self._lock = threading.RLock()
        self._command: VelocitySetpoint | None = None
        self._last_sent_s = -1e9
        self._refreshed_s = -1e9
        self.started_s: float | None = None
        self.sent = 0
        self._timer: Timer | None = None

    def start(self) -> None:
        if self._timer is None:
            self.started_s = self.clock.now()
            # ticks at twice the rate: a stale command turns to zero within half a period
            self._timer = self.clock.every(self.period_s / 2.0, self._on_timer)

    def stop(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    @property
    def streaming_s(self) -> float:
        """For how long setpoints have streamed (0 before start)."""
        return 0.0 if self.started_s is None else self.clock.now() - self.started_s

    @property
    def command(self) -> VelocitySetpoint | None:
        return self._command

    def set(self, command: VelocitySetpoint | None, send_now: bool = False) -> None:
        """What the companion commands from now on; ``send_now`` sends it at once."""
        with self._lock:
            self._command = command
            self._refreshed_s = self.clock.now()
            if send_now:
                self._send(command)

    def _on_timer(self) -> None:
        with self._lock:
            now = self.clock.now()
            stale_s = now - self._refreshed_s
            fresh = stale_s <= COMMAND_TTL_PERIODS * self.period_s
            gone_stale = not fresh and self._command is not None and not self._sent_zero
            if now - self._last_sent_s < 0.999 * self.period_s and not gone_stale:
                return  # the owner sent lately
            moving_stale = self._command is not None and stale_s > self.stall_handover_s
            if moving_stale and self._ours():  # once: the hand-over ends ours()
                self._stall_hand_over(stale_s)
                return
            self._send(self._command if fresh else None)

    def _ours(self) -> bool:
        if self.guard is None:
            st = self.link.state
            return st.armed and st.engaged_mode
        return self.guard.ours()

    def _prestream(self) -> bool:
        if self.guard is None:
            return self.link.state.kind is Autopilot.PX4
        return self.guard.may_prestream

    def _stall_hand_over(self, stale_s: float) -> None:
        """The loop has not refreshed its command for ``stall_handover_s``: the mode change
        goes out from the timer, unconfirmed (the loop that would await its ACK is hung)."""
        log.error("the loop's command is %.1f s stale: handing over", stale_s)
        self.guard.handed_over = True
        for mode in self.guard.hand_over_modes()[:1]:
            try:
                self.link.set_mode(mode, wait=False)
            except Exception:
                log.exception("stall hand-over to %s failed", mode)

    def _send(self, command: VelocitySetpoint | None) -> None:
        now = self.clock.now()
        if self._ours():
            if command is None and self.guard is not None and not self.guard.zero_allowed:
                return  # an ArduCopter take-off: the autopilot climbs, a target would end it
            sp = command if command is not None else VelocitySetpoint.stop(now)
        elif self._prestream():
            sp = VelocitySetpoint.stop(now)  # moves nothing; keeps OFFBOARD possible
        else:
            return  # not ours: nothing at all
        if self.guard is not None:
            sp = self.guard.validated(sp)
        self.link.send_velocity(sp)
        self._sent_zero = not (sp.forward_m_s or sp.right_m_s or sp.down_m_s or sp.yaw_rate_rad_s)
        self._last_sent_s = self.clock.now()
        self.sent += 1


__all__ = ["SetpointStream"]
