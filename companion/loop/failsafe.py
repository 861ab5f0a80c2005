"""The companion's failsafe rules: small pure functions of the link, camera and mode state.

Order matters and is the order of :func:`assess`: a lost link silences us before anything
else; without arming or GUIDED/OFFBOARD we never command (never fight the pilot); late
heartbeats hold (so the last command a dying link carried is a stop); a camera lost for too
long hands the vehicle to the autopilot's own mode; a stale frame holds.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from beesight.companion.settings import FailsafeConfig

DEGRADED_STOPS_S = 0.35  # zero velocity this long once heartbeats are late (3 at 10 Hz)


class Reason(enum.Enum):
    ENGAGED = "engaged"
    LINK_DEGRADED = "link_degraded"
    LINK_LOST = "link_lost"
    NOT_ARMED = "not_armed"
    NOT_GUIDED = "not_guided"
    PILOT_TOOK_OVER = "pilot_took_over"
    NOT_ENGAGED = "not_engaged"  # armed in GUIDED/OFFBOARD, but not engaged for us (yet)
    HANDED_OVER = "handed_over"  # the stop path gave the vehicle to the autopilot
    NO_FRAME_YET = "no_frame_yet"
    STALE_FRAME = "stale_frame"
    CAMERA_LOST = "camera_lost"


class Action(enum.Enum):
    SEND_SETPOINT = "send_setpoint"  # the controller's command
    SEND_STOP = "send_stop"  # zero velocity: hold
    SWITCH_MODE = "switch_mode"  # hand over to the autopilot's camera-lost mode, then silence
    SILENT = "silent"  # send nothing (not ours to command)


@dataclass(frozen=True)
class Inputs:
    heartbeat_age_s: float
    armed: bool
    engaged_mode: bool  # GUIDED (ArduPilot) or OFFBOARD (PX4)
    frame_age_s: float  # since the newest frame's capture; inf before the first
    camera_alive: bool
    seen_frame: bool


@dataclass(frozen=True)
class Assessment:
    reason: Reason
    action: Action


def assess(
    x: Inputs,
    cfg: FailsafeConfig,
    heartbeat_timeout_s: float,
    locked_out: bool,
    camera_action_done: bool,
    hold_on_camera_lost: bool = False,
    engaged: bool = True,
    handed_over: bool = False,
) -> Assessment:
    """``hold_on_camera_lost``: the camera-lost action is to hold at zero velocity in the
    current mode (PX4's HOLD) rather than to hand over to another mode."""
    if x.heartbeat_age_s > heartbeat_timeout_s:
        return Assessment(Reason.LINK_LOST, Action.SILENT)
    if not x.armed:
        return Assessment(Reason.NOT_ARMED, Action.SILENT)
    if not x.engaged_mode:
        return Assessment(Reason.NOT_GUIDED, Action.SILENT)
    if locked_out:
        return Assessment(Reason.PILOT_TOOK_OVER, Action.SILENT)
    if handed_over:
        return Assessment(Reason.HANDED_OVER, Action.SILENT)
    if not engaged:
        return Assessment(Reason.NOT_ENGAGED, Action.SILENT)
    if x.heartbeat_age_s > cfg.link_degraded_s:
        # heartbeats are late: make zero velocity the last thing the autopilot heard, so
        # that if the link now dies it holds instead of flying the last command on; then
        # silence, so that an autopilot that rebooted meanwhile gets nothing before the
        # companion has heard from it (and seen it armed in GUIDED/OFFBOARD)
        if x.heartbeat_age_s - cfg.link_degraded_s <= DEGRADED_STOPS_S:
            return Assessment(Reason.LINK_DEGRADED, Action.SEND_STOP)
        return Assessment(Reason.LINK_DEGRADED, Action.SILENT)
    camera_lost = (not x.camera_alive) or (x.seen_frame and x.frame_age_s > cfg.camera_lost_s)
    if camera_lost:
        if hold_on_camera_lost:
            return Assessment(Reason.CAMERA_LOST, Action.SEND_STOP)
        return Assessment(
            Reason.CAMERA_LOST, Action.SILENT if camera_action_done else Action.SWITCH_MODE
        )
    if not x.seen_frame:
        return Assessment(Reason.NO_FRAME_YET, Action.SEND_STOP)
    if x.frame_age_s * 1000.0 > cfg.stale_frame_ms:
        return Assessment(Reason.STALE_FRAME, Action.SEND_STOP)
    return Assessment(Reason.ENGAGED, Action.SEND_SETPOINT)
