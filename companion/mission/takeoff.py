"""Take-off and landing. The take-off is watched all the way, for both autopilots: height
data older than 0.4 s, a lost link, a mode change (the vehicle no longer ours) or a climb past
the target by ``[companion.failsafe] takeoff_height_margin_m`` abort with MissionError, and
the mission's stop path runs on the way out. ``m`` is the :class:`Mission`."""

from __future__ import annotations

from beesight.companion.loop.guard import Phase, PilotTookOver
from beesight.companion.mavlink.dialect import mavlink
from beesight.companion.mavlink.modes import Mode
from beesight.control.types import VelocitySetpoint

PX4_CLIMB_MIN_M_S = 0.3
PX4_CLIMB_MAX_M_S = 1.0
TAKEOFF_HEIGHT_MAX_AGE_S = 0.4  # take-off: height data older than this (8 of 20 Hz) aborts


def _error(text: str):
    from beesight.companion.mission.errors import MissionError

    return MissionError(text)


def take_off(m, height_m: float, timeout_s: float = 30.0) -> None:
    """Climb to ``height_m``, watched all the way: height data older than 0.4 s, a lost
    link, a mode change or a climb past the target by ``takeoff_height_margin_m`` abort
    (MissionError; the stop path runs on the way out). ArduPilot: MAV_CMD_NAV_TAKEOFF in
    GUIDED. PX4: NAV_TAKEOFF would switch to AUTO.TAKEOFF and then AUTO.LOITER, out of
    OFFBOARD; instead the mission climbs with OFFBOARD velocity setpoints (up at
    0.3-1 m/s, slowing into the target height), then holds at zero velocity."""
    m.guard.require("takeoff")
    with m.guard.phase_of(Phase.TAKEOFF, then=Phase.HOVER):
        if m.is_px4:
            return px4_climb(m, height_m, timeout_s)
        result = m.link.command_ack(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, height_m)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise _error(f"takeoff: refused (MAV_RESULT {result})")
        m.wait_for(
            f"takeoff to {height_m:g} m",
            lambda: (m.state.height_m or 0.0) >= height_m - 0.15,
            timeout_s,
            every=lambda: climb_check(m, height_m),
        )


def climb_check(m, height_m: float) -> None:
    """Raise MissionError when the climb is no longer watched or no longer ours."""
    age_s = m.clock.now() - m.state.last_position_s
    why = None
    if age_s > TAKEOFF_HEIGHT_MAX_AGE_S:
        why = f"height data {age_s:.2f} s old"
    elif m.link.heartbeat_age_s() > m.cfg.companion.link.heartbeat_timeout_s:
        why = "link lost"
    elif not m.guard.ours():
        why = f"mode {m.state.mode}{', pilot took over' if m.guard.took_over else ''}"
    elif (m.state.height_m or 0.0) > height_m + m.cfg.companion.failsafe.takeoff_height_margin_m:
        why = f"climbed to {m.state.height_m:.2f} m, past {height_m:g} m"
    if why is not None:
        m.stream.set(None)  # zero velocity while ours
        if m.guard.took_over:
            raise PilotTookOver(f"takeoff: {why}")
        raise _error(f"takeoff aborted: {why}")


def px4_climb(m, height_m: float, timeout_s: float) -> None:
    if m.state.mode != Mode.OFFBOARD or not m.state.armed:
        raise _error(
            f"takeoff on PX4 climbs in OFFBOARD: arm and set OFFBOARD first "
            f"(mode {m.state.mode}, {'armed' if m.state.armed else 'disarmed'})"
        )

    def climb() -> None:
        climb_check(m, height_m)
        error_m = height_m - (m.state.height_m or 0.0)
        up = min(PX4_CLIMB_MAX_M_S, max(PX4_CLIMB_MIN_M_S, 0.8 * error_m))
        m.stream.set(VelocitySetpoint(0.0, 0.0, -up, 0.0, m.clock.now()))

    try:
        m.wait_for(
            f"takeoff to {height_m:g} m",
            lambda: (m.state.height_m or 0.0) >= height_m - 0.15,
            timeout_s,
            every=climb,
        )
    finally:
        m.stream.set(None)  # hold: zero velocity in OFFBOARD


def land(m, wait: bool = True, timeout_s: float = 60.0) -> None:
    """ArduPilot: MAV_CMD_NAV_LAND. PX4: AUTO.LAND (DO_SET_MODE 4/6). Only while the vehicle
    is ours: after a takeover (ArduCopter takes NAV_LAND from any mode) it raises
    PilotTookOver and sends nothing."""
    m.guard.require("land")
    with m.guard.phase_of(Phase.LAND):
        if m.is_px4:
            m.stream.set(None)
            m.set_mode(Mode.LAND)
        else:
            m.guard.release("landing")
            result = m.link.command_ack(mavlink.MAV_CMD_NAV_LAND)
            if result != mavlink.MAV_RESULT_ACCEPTED:
                raise _error(f"land: refused (MAV_RESULT {result})")
        if wait:
            m.wait_for("landed and disarmed", lambda: not m.state.armed, timeout_s)
