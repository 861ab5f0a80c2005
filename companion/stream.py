"""The setpoint stream: SET_POSITION_TARGET_LOCAL_NED at a fixed rate from a timer of the
clock's, independent of frames, model compilation, waits and camera start-up.

MAVSDK's offboard plugin does the same: once started it re-sends the last setpoint from its
own timer (``OffboardImpl::send_velocity_body`` stores it, a call-every at 20 Hz sends it),
so PX4's offboard "proof of life" never lapses while the application is busy. Here:

- ``command`` is what the companion commands now (None: it is not commanding). Its owner
  (the avoidance loop, each period; a mission's climb) refreshes it; the timer sends it only
  while fresh (refreshed within 1.5 periods) and while the vehicle is armed in the mode the
  companion commands in (GUIDED or OFFBOARD, by the latest heartbeat), and otherwise sends
  what "not commanding" sends. The loop sends its commands itself (state polled, failsafes
  assessed, then sent), so the timer only fills the gaps when the loop is busy or absent.
- PX4: when not commanding, zero velocity is streamed (PX4 ignores setpoints outside
  OFFBOARD; they keep the stream alive, so a pilot or a script can switch to OFFBOARD at any
  moment, and PX4 never sees a gap longer than one period while the companion runs).
- ArduPilot: when not commanding, nothing is sent (GUIDED has no such rule, and silence
  outside GUIDED is what the companion has always done there).

A command sent at once (a new frame's) restarts the period: the stream resumes from it.
"""

from __future__ import annotations

import threading

from beesight.companion.autopilot_state import Autopilot
from beesight.companion.clock import Clock, Timer
from beesight.companion.link import MavlinkLink
from beesight.control.types import VelocitySetpoint

COMMAND_TTL_PERIODS = 1.5


class SetpointStream:
    def __init__(self, link: MavlinkLink, rate_hz: float, clock: Clock) -> None:
        self.link = link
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
            self._timer = self.clock.every(self.period_s, self._on_timer)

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
            if now - self._last_sent_s < 0.999 * self.period_s:
                return  # the owner sent lately
            st = self.link.state
            fresh = now - self._refreshed_s <= COMMAND_TTL_PERIODS * self.period_s
            ours = st.armed and st.engaged_mode
            self._send(self._command if fresh and ours else None)

    def _send(self, command: VelocitySetpoint | None) -> None:
        if command is None:
            if self.link.state.kind is not Autopilot.PX4:
                return
            command = VelocitySetpoint.stop(self.clock.now())
        self.link.send_velocity(command)
        self._last_sent_s = self.clock.now()
        self.sent += 1


__all__ = ["SetpointStream"]
