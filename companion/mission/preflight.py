"""Pre-flight checks of the autopilot's own failsafes: how long it flies on by itself when
the companion's setpoints stop (the last line of defence when the companion dies, kill -9
or a power cut, where no stop path can run).

- ArduCopter ``GUID_TIMEOUT`` (s, default 3, range 0.1-5; ArduCopter/Parameters.cpp): a
  velocity target is flown on this long after the last setpoint.
- PX4 ``COM_OF_LOSS_T`` (s, default 1; commander_params.c): OFFBOARD is left this long after
  the stream stops, into ``COM_OBL_RC_ACT`` (0 Position, 1 Altitude, 2 Manual, 3 Return,
  4 Land, 5 Hold, 6 Terminate, 7 Disarm): without a pilot on the sticks only 3, 4 and 5 stop
  the vehicle by themselves.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from beesight.companion.mavlink.dialect import mavlink
from beesight.companion.mavlink.modes import Autopilot

PX4_SAFE_LOSS_ACTIONS = {3: "Return", 4: "Land", 5: "Hold"}
PARAMS = {
    Autopilot.ARDUPILOT: ("GUID_TIMEOUT",),
    Autopilot.PX4: ("COM_OF_LOSS_T", "COM_OBL_RC_ACT"),
}


@dataclass(frozen=True)
class Finding:
    ok: bool
    text: str


def decoded(kind: Autopilot, raw: float, param_type: int) -> float:
    """A PARAM_VALUE's value: PX4 sends INT32 parameters as their bytes in the float field
    (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); ArduPilot casts them to float."""
    if kind is Autopilot.PX4 and param_type == mavlink.MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(raw)


def assess_failsafes(
    kind: Autopilot, values: dict[str, float | None], bound_s: float
) -> list[Finding]:
    """Pure: what the autopilot's own setpoint-loss failsafe allows against ``bound_s``."""
    out = []
    for name in PARAMS.get(kind, ()):
        v = values.get(name)
        if v is None:
            out.append(Finding(False, f"{name}: no answer (cannot tell how long it flies on)"))
        elif name in ("GUID_TIMEOUT", "COM_OF_LOSS_T"):
            ok = v <= bound_s
            out.append(
                Finding(
                    ok,
                    f"{name} = {v:g} s: "
                    + ("within" if ok else "flies on longer than")
                    + f" max_uncommanded_s ({bound_s:g} s)",
                )
            )
        else:
            action = PX4_SAFE_LOSS_ACTIONS.get(int(v))
            out.append(
                Finding(
                    action is not None,
                    f"{name} = {int(v)}: "
                    + (
                        f"{action} on offboard loss"
                        if action
                        else "needs a pilot on the sticks after an offboard loss (set 5, Hold)"
                    ),
                )
            )
    return out


def read_failsafes(mission, timeout_s: float = 3.0) -> dict[str, float | None]:
    """Ask the autopilot for its failsafe parameters (PARAM_REQUEST_READ, resent every 0.5 s)."""
    link = mission.link
    names = PARAMS.get(link.state.kind, ())
    deadline = mission.clock.now() + timeout_s
    while mission.clock.now() < deadline and any(n not in link.params for n in names):
        for n in names:
            if n not in link.params:
                link.request_param(n)
        mission.wait_for("parameters", lambda: all(n in link.params for n in names), 0.5, False)
    return {
        n: decoded(link.state.kind, *link.params[n]) if n in link.params else None for n in names
    }


def check_failsafes(mission) -> list[Finding]:
    """Read and assess the autopilot's failsafes, each finding logged."""
    import logging

    log = logging.getLogger("beesight.preflight")
    values = read_failsafes(mission)
    bound = mission.cfg.companion.failsafe.max_uncommanded_s
    findings = assess_failsafes(mission.state.kind, values, bound)
    for f in findings:
        log.log(logging.INFO if f.ok else logging.WARNING, "pre-flight: %s", f.text)
    return findings
