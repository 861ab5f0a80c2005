"""The parameters the simulated autopilots answer (PARAM_REQUEST_READ -> PARAM_VALUE): the
failsafes a companion checks before flying, with the values they are simulated with.

ArduPilot sends every value as a float (``GCS_MAVLINK::send_parameter_value``, ints cast);
PX4 sends INT32 parameters as their bytes in the float field (byte-wise encoding,
``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``, mavlink_parameters.cpp).
"""

from __future__ import annotations

import struct

from beesight.companion.mavlink.dialect import mavlink

REAL32, INT32 = mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT32


def parameters(autopilot) -> dict[str, tuple[float, int]]:
    """Name -> (value, MAV_PARAM_TYPE) as the autopilot simulates them."""
    if autopilot.kind == "px4":
        from beesight.sitl.autopilot.px4 import COM_OF_LOSS_T_S, POSCTL

        # COM_OBL_RC_ACT: 0 Position (the default), 5 Hold (the LOITER loss action)
        action = 0 if autopilot.offboard_loss_mode == POSCTL else 5
        return {"COM_OF_LOSS_T": (COM_OF_LOSS_T_S, REAL32), "COM_OBL_RC_ACT": (action, INT32)}
    from beesight.sitl.autopilot.ardupilot import GUID_TIMEOUT_S

    return {"GUID_TIMEOUT": (GUID_TIMEOUT_S, REAL32)}


def answer(autopilot, msg) -> list:
    """PARAM_VALUE for a PARAM_REQUEST_READ by name (none for an unknown name, as both do)."""
    table = parameters(autopilot)
    name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
    if name not in table:
        return []
    value, kind = table[name]
    if autopilot.kind == "px4" and kind == INT32:
        value = struct.unpack("<f", struct.pack("<i", int(value)))[0]
    names = sorted(table)
    return [
        autopilot.mav.param_value_encode(
            name.encode(), float(value), kind, len(names), names.index(name)
        )
    ]
