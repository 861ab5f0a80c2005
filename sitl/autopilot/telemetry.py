"""The simulated ArduCopter's outgoing messages: HEARTBEAT and the telemetry streams."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from beesight.companion.mavlink.dialect import mavlink

if TYPE_CHECKING:
    from beesight.sitl.autopilot.ardupilot import SimAutopilot


GUIDED_MODES = (4, 5, 6, 16, 17)
"""ArduCopter modes that report MAV_MODE_FLAG_GUIDED_ENABLED (GUIDED, LOITER, RTL, POSHOLD,
BRAKE)."""


def heartbeat_message(
    mav, autopilot: int, custom_mode: int, guided: bool, armed: bool, flying: bool
):
    """A quadrotor's HEARTBEAT as ArduCopter and PX4 send it: custom mode, the guided and
    armed flags, active while flying."""
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    if guided:
        base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    if armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    status = mavlink.MAV_STATE_ACTIVE if flying else mavlink.MAV_STATE_STANDBY
    return mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, autopilot, base, custom_mode, status)


def heartbeat(ap: SimAutopilot):
    guided = ap.mode in GUIDED_MODES
    return heartbeat_message(
        ap.mav, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, ap.mode, guided, ap.armed, ap.flying
    )


def encode_message(ap: SimAutopilot, msg_id: int):
    s = ap.vehicle.state
    t_ms = int(ap.now_s * 1000) & 0xFFFFFFFF
    h = ap.home_ned_m
    if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
        return ap.heartbeat()
    if msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE:
        p, q, r = s.rates_body_rad_s
        return ap.mav.attitude_encode(t_ms, s.roll_rad, s.pitch_rad, s.yaw_rad, p, q, r)
    if msg_id == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
        if not ap.ready:
            return None  # no position estimate yet
        (n, e, d), (vn, ve, vd) = s.position_ned_m, s.velocity_ned_m_s
        return ap.mav.local_position_ned_encode(t_ms, n - h[0], e - h[1], d - h[2], vn, ve, vd)
    if msg_id == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
        if not ap.ready:
            return None
        vn, ve, vd = s.velocity_ned_m_s
        hdg = int(math.degrees(s.yaw_rad) % 360 * 100)
        return ap.mav.global_position_int_encode(
            t_ms,
            int(s.lat_deg * 1e7),
            int(s.lon_deg * 1e7),
            int((584.0 + s.height_m) * 1000),
            int(s.height_m * 1000),
            int(vn * 100),
            int(ve * 100),
            int(vd * 100),
            hdg,
        )
    if msg_id == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
        sensors = (
            mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
            | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mavlink.MAV_SYS_STATUS_SENSOR_GPS
            | mavlink.MAV_SYS_STATUS_AHRS
        )
        health = sensors if ap.ready else sensors & ~mavlink.MAV_SYS_STATUS_SENSOR_GPS
        return ap.mav.sys_status_encode(
            sensors,
            sensors,
            health,
            250,
            12600,
            1000,
            90,
            0,
            ap.counters["bad_data"] & 0xFFFF,
            0,
            0,
            0,
            0,
        )
    if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        caps = (
            mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        )
        return ap.mav.autopilot_version_encode(
            caps,
            (4 << 24) | (7 << 16) | (0 << 8) | 255,
            0,
            0,
            0,
            [0] * 8,
            [0] * 8,
            [0] * 8,
            0,
            0,
            ap.system_id,
            [0] * 18,
        )
    return None
