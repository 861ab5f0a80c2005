"""The one place pymavlink is imported, with MAVLink 2 switched on.

pymavlink picks its protocol version from the MAVLINK20 environment variable when mavutil is
first imported; setting it here, before that import, keeps the choice out of everyone else's
way. Import ``mavutil`` and ``mavlink`` from this module, never from pymavlink directly.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from beesight.control.types import VelocitySetpoint  # noqa: E402

__all__ = ["VELOCITY_YAW_RATE_MASK", "mavlink", "mavutil", "velocity_target"]

VELOCITY_YAW_RATE_MASK = 0x05C7
"""SET_POSITION_TARGET_LOCAL_NED type_mask: use vx, vy, vz and yaw rate; ignore position,
acceleration and yaw (the POSITION_TARGET_TYPEMASK bits 0-2, 6-8 and 10 set)."""


def velocity_target(
    mav: mavlink.MAVLink,
    sp: VelocitySetpoint,
    *,
    frame: int,
    boot_ms: int = 0,
    target: tuple[int, int] = (1, 1),
) -> mavlink.MAVLink_set_position_target_local_ned_message:
    """``sp`` as the SET_POSITION_TARGET_LOCAL_NED a companion streams: velocity and yaw
    rate in ``frame`` (ArduPilot MAV_FRAME_BODY_OFFSET_NED, PX4 MAV_FRAME_BODY_NED: both
    rotate the body velocity by the heading alone), to ``target`` (system, component)."""
    return mav.set_position_target_local_ned_encode(
        boot_ms,
        target[0],
        target[1],
        frame,
        VELOCITY_YAW_RATE_MASK,
        0.0,
        0.0,
        0.0,
        sp.forward_m_s,
        sp.right_m_s,
        sp.down_m_s,
        0.0,
        0.0,
        0.0,
        0.0,
        sp.yaw_rate_rad_s,
    )
