"""SET_POSITION_TARGET_LOCAL_NED as ArduCopter reads it in GUIDED: frames, type masks and
sanity checks, decoded into a :class:`FlightTarget`. Pure.

Frames LOCAL_NED (1, positions from the EKF origin), LOCAL_OFFSET_NED (7, positions from the
vehicle), BODY_NED (8) and BODY_OFFSET_NED (9) (body frames rotated by the current yaw
only). Masks: velocity only 0x0DC7 (the vehicle turns to face its travel), velocity + yaw
rate 0x05C7 (yaw rate 0 holds the heading), position 0x0DF8. Anything else, NaN or absurd
values: no target, and the autopilot stops.
"""

from __future__ import annotations

import math

from beesight.companion.mavlink.dialect import mavlink
from beesight.sitl.vehicle.dynamics import RigidBodyState
from beesight.sitl.vehicle.flight_controller import FlightTarget
from beesight.vision.frames import body_to_world_yaw_only

MAX_SETPOINT_SPEED_M_S = 30.0
MAX_SETPOINT_OFFSET_M = 10_000.0
MASK_POS_IGNORE = 0x007
MASK_VEL_IGNORE = 0x038
MASK_ACC_IGNORE = 0x1C0
MASK_YAW_IGNORE = 0x400
MASK_YAW_RATE_IGNORE = 0x800
GUIDED_FRAMES = (
    mavlink.MAV_FRAME_LOCAL_NED,
    mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
    mavlink.MAV_FRAME_BODY_NED,
    mavlink.MAV_FRAME_BODY_OFFSET_NED,
)


def decode_position_target(
    msg,
    s: RigidBodyState,
    home_ned_m: tuple[float, float, float],
    frames: tuple[int, ...] = GUIDED_FRAMES,
) -> tuple[FlightTarget | None, str]:
    """(target, "accepted") or (None, why) with why one of bad_frame, unsupported_mask, nan,
    absurd. ``frames``: the coordinate frames the autopilot accepts (ArduCopter's GUIDED
    by default; PX4's offboard takes LOCAL_NED and BODY_NED only)."""
    frame, mask = int(msg.coordinate_frame), int(msg.type_mask)
    if frame not in frames:
        return None, "bad_frame"
    use_pos = (mask & MASK_POS_IGNORE) != MASK_POS_IGNORE
    use_vel = (mask & MASK_VEL_IGNORE) != MASK_VEL_IGNORE
    use_acc = (mask & MASK_ACC_IGNORE) != MASK_ACC_IGNORE
    use_yaw = not mask & MASK_YAW_IGNORE
    use_yaw_rate = not mask & MASK_YAW_RATE_IGNORE
    if use_acc or not (use_pos or use_vel):
        return None, "unsupported_mask"
    values = []
    if use_pos:
        values += [msg.x, msg.y, msg.z]
    if use_vel:
        values += [msg.vx, msg.vy, msg.vz]
    if use_yaw:
        values.append(msg.yaw)
    if use_yaw_rate:
        values.append(msg.yaw_rate)
    if not all(math.isfinite(v) for v in values):
        return None, "nan"
    if use_vel and math.sqrt(msg.vx**2 + msg.vy**2 + msg.vz**2) > MAX_SETPOINT_SPEED_M_S:
        return None, "absurd"
    if use_pos and max(abs(msg.x), abs(msg.y), abs(msg.z)) > MAX_SETPOINT_OFFSET_M:
        return None, "absurd"
    body = frame in (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED)
    yaw = s.yaw_rad
    yaw_kw: dict = {"yaw_mode": "travel"}
    if use_yaw:
        yaw_kw = {"yaw_mode": "hold", "yaw_rad": msg.yaw}
    elif use_yaw_rate:
        yaw_kw = (
            {"yaw_mode": "hold", "yaw_rad": yaw}
            if msg.yaw_rate == 0.0
            else {"yaw_mode": "rate", "yaw_rate_rad_s": msg.yaw_rate}
        )
    if use_pos:
        if frame == mavlink.MAV_FRAME_LOCAL_NED:
            h = home_ned_m
            pos = (h[0] + msg.x, h[1] + msg.y, h[2] + msg.z)
        else:
            dn, de = body_to_world_yaw_only(msg.x, msg.y, yaw) if body else (msg.x, msg.y)
            pn, pe, pd = s.position_ned_m
            pos = (pn + dn, pe + de, pd + msg.z)
        return FlightTarget("position", position_ned_m=pos, **yaw_kw), "accepted"
    else:
        vn, ve = body_to_world_yaw_only(msg.vx, msg.vy, yaw) if body else (msg.vx, msg.vy)
        return FlightTarget("velocity", velocity_ned_m_s=(vn, ve, msg.vz), **yaw_kw), "accepted"


STOP_ACCEL_M_S2 = 2.5  # ArduCopter's WPNAV_ACCEL and PILOT_ACCEL_Z defaults (250 cm/s2)
BRAKE_ACCEL_M_S2 = 7.5  # mode_brake.cpp BRAKE_MODE_DECEL_RATE (750 cm/s2), both axes


def stopping_point(pos_ned_m, vel_ned_m_s, braking: bool = False):
    """Where a hold begun now comes to rest: ArduCopter's position controller starts a hold
    from the current velocity (AC_PosControl ``get_stopping_point_xy_cm`` / ``_z_cm``: the
    position plus v|v| / 2a), rather than springing back to where the switch came; BRAKE
    decelerates harder than LOITER."""
    accel_m_s2 = BRAKE_ACCEL_M_S2 if braking else STOP_ACCEL_M_S2
    return tuple(
        p + v * abs(v) / (2.0 * accel_m_s2) for p, v in zip(pos_ned_m, vel_ned_m_s, strict=True)
    )
