"""The start-up's steps that talk to the autopilot: the mode (engaging the companion, or
giving the vehicle away) and arming. ``m`` is the :class:`Mission`
(:class:`~beesight.companion.mission.host.MissionHost`)."""

from __future__ import annotations

from beesight.companion.loop.guard import PilotTookOver
from beesight.companion.mavlink.dialect import mavlink
from beesight.companion.mavlink.modes import ENGAGED_MODES, Autopilot, Mode
from beesight.companion.mission.errors import MissionError

OFFBOARD_PRESTREAM_S = 1.5  # PX4 wants > 1 s of stream before OFFBOARD (20 Hz x 1.5 s works)


def set_mode(m, name: str, previous_unfinished: bool, timeout_s: float = 5.0) -> None:
    """Switch the autopilot's mode. The engaged mode (GUIDED / OFFBOARD) engages the
    companion; any other mode is the companion giving the vehicle away (it is not ours
    afterwards). Refused once the pilot took over, and refused to engage an armed vehicle
    after a run that did not finish (``previous_unfinished``: the pilot engages)."""
    m.guard.check()
    if m.guard.took_over:
        raise PilotTookOver(f"set mode {name}: the pilot took over (mode {m.link.state.mode})")
    engaging = name in ENGAGED_MODES
    if engaging and previous_unfinished and m.link.state.armed:
        raise MissionError(
            f"set mode {name}: the previous run did not finish and the vehicle is"
            " armed: waiting for the pilot to engage"
        )
    if name == Mode.OFFBOARD and m.link.state.kind is Autopilot.PX4:
        _await_offboard_signal(m)
    if not engaging:
        m.guard.release(f"the mission set {name}")
    result = m.link.set_mode(name)
    if result != mavlink.MAV_RESULT_ACCEPTED:
        raise MissionError(f"set mode {name}: refused (MAV_RESULT {result})")
    if engaging:
        m.guard.engage_by_command()
    m.link.request_heartbeat()
    m.wait_for(f"mode {name}", lambda: m.link.state.mode == name, timeout_s)


def _await_offboard_signal(m) -> None:
    """PX4 enters OFFBOARD only once setpoints have streamed (> 2 Hz) for more than a
    second (docs: flight_modes/offboard); the mission's stream has run since it began,
    so this waits only right after start-up."""
    remaining = OFFBOARD_PRESTREAM_S - m.stream.streaming_s
    if remaining > 0:
        m.wait_for("setpoint stream", lambda: False, remaining, raise_on_timeout=False)


def arm(m, timeout_s: float = 10.0) -> None:
    """MAV_CMD_COMPONENT_ARM_DISARM, again every 0.5 s while refused (pre-arm checks still
    settling), until ``timeout_s``; then wait for the heartbeat to say armed."""
    m.guard.check()
    deadline = m.clock.now() + timeout_s
    while True:
        result = m.link.command_ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if result == mavlink.MAV_RESULT_ACCEPTED:
            break
        if m.clock.now() > deadline:
            raise MissionError(
                f"arm: refused (MAV_RESULT {result}); last messages: "
                f"{m.link.state.statustexts[-3:]}"
            )
        m.wait_for("arm again", lambda: False, 0.5, raise_on_timeout=False)
    m.link.request_heartbeat()
    m.wait_for("armed", lambda: m.link.state.armed, 5.0)
