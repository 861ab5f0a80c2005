"""ArduCopter's numbers as its firmware defines them, for the simulated ArduCopter: the
custom mode numbers (``enum class Mode::Number``, ArduCopter/mode.h), which modes this SITL
flies, arms in and holds in, and the telemetry it streams by default and per
REQUEST_DATA_STREAM group (GCS_MAVLink's ``ap_message`` streams)."""

from __future__ import annotations

from beesight.companion.mavlink.dialect import mavlink

COPTER_MODES = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "CIRCLE": 7,
    "LAND": 9,
    "DRIFT": 11,
    "SPORT": 13,
    "FLIP": 14,
    "AUTOTUNE": 15,
    "POSHOLD": 16,
    "BRAKE": 17,
}
MODE_NAMES = {v: k for k, v in COPTER_MODES.items()}
SUPPORTED_MODES = {0, 2, 4, 5, 6, 9, 16, 17}
ARMABLE_MODES = {0, 2, 4, 5, 16}

DEFAULT_INTERVALS_S = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 0.25,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.25,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.25,
}
STREAMS = {  # REQUEST_DATA_STREAM ids -> messages
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (mavlink.MAVLINK_MSG_ID_SYS_STATUS,),
    mavlink.MAV_DATA_STREAM_POSITION: (
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    ),
    mavlink.MAV_DATA_STREAM_EXTRA1: (mavlink.MAVLINK_MSG_ID_ATTITUDE,),
}
