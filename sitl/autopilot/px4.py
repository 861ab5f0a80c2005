"""A simulated PX4 multicopter for the subset of MAVLink a companion computer uses: the
same vehicle and telemetry as the simulated ArduCopter (:mod:`sitl.autopilot`), with PX4's
modes, mode encoding and OFFBOARD rules.

Each rule and where it comes from (PX4 v1.15 documentation and source; observed on PX4
v1.15.4 SITL, shared/autopilot-facts.md):

- HEARTBEAT ``autopilot`` MAV_AUTOPILOT_PX4 (12), ``type`` MAV_TYPE_QUADROTOR, and
  ``custom_mode`` = main mode << 16 | sub mode << 24 (``px4_custom_mode.h``: union
  ``px4_custom_mode`` {reserved: 16 bits, main_mode: 8, sub_mode: 8}). Main modes 1 MANUAL,
  2 ALTCTL, 3 POSCTL, 4 AUTO, 5 ACRO, 6 OFFBOARD, 7 STABILIZED; AUTO sub modes 2 TAKEOFF,
  3 LOITER, 4 MISSION, 5 RTL, 6 LAND. It boots in AUTO.LOITER.
- MAV_CMD_DO_SET_MODE: param1 MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 the main mode (not
  shifted), param3 the sub mode (``Commander::handle_command``, VEHICLE_CMD_DO_SET_MODE).
- OFFBOARD needs the "proof of life" of a setpoint stream: "PX4 enables offboard control
  only after receiving the signal for more than a second" and at more than 2 Hz (docs,
  flight_modes/offboard; ``offboardCheck.cpp`` in commander's HealthAndArmingChecks, against
  COM_OF_LOSS_T). A switch without it is refused (TEMPORARILY_REJECTED, "Switching to
  Offboard is currently not possible").
- Offboard loss: no setpoint for COM_OF_LOSS_T (1 s by default) -> "Failsafe activated" and
  the COM_OBL_RC_ACT action: by default POSCTL, which with no sticks descends, lands and
  disarms (observed ~10 s); ``offboard_loss_action = "LOITER"`` models COM_OBL_RC_ACT = 5
  (Hold).
- SET_POSITION_TARGET_LOCAL_NED in OFFBOARD: frames MAV_FRAME_LOCAL_NED and
  MAV_FRAME_BODY_NED only (docs: "PX4 supports the coordinate frames MAV_FRAME_LOCAL_NED and
  MAV_FRAME_BODY_NED"), body velocities rotated by yaw only (``mavlink_receiver.cpp``,
  handle_message_set_position_target_local_ned); any setpoint counts as proof of life, in
  any mode.
- MAV_CMD_NAV_TAKEOFF switches to AUTO.TAKEOFF, climbs to MIS_TAKEOFF_ALT (2.5 m), then
  AUTO.LOITER. MAV_CMD_NAV_LAND and AUTO.LAND descend at MPC_LAND_SPEED (0.7 m/s) and
  disarm on the ground.
- Arming needs a position estimate; armed and not taken off within COM_DISARM_PRFLT (10 s):
  "Disarmed by auto preflight disarming". Flying is the land detector's: above 0.3 m.
"""

from __future__ import annotations

import math

from beesight.companion.mavlink.dialect import mavlink
from beesight.sitl.autopilot.ardupilot import FORCE_MAGIC, GuidedTarget, SimAutopilot
from beesight.sitl.autopilot.guided_setpoints import decode_position_target
from beesight.sitl.autopilot.telemetry import heartbeat_message
from beesight.sitl.vehicle.flight_controller import FlightTarget
from beesight.sitl.vehicle.simulated import IDLE

MAIN_MODES = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6}
AUTO_SUB_MODES = {"TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


POSCTL = px4_custom_mode(3)
ALTCTL = px4_custom_mode(2)
OFFBOARD = px4_custom_mode(6)
TAKEOFF = px4_custom_mode(4, 2)
LOITER = px4_custom_mode(4, 3)
RTL = px4_custom_mode(4, 5)
LAND = px4_custom_mode(4, 6)
SUPPORTED = {POSCTL, ALTCTL, OFFBOARD, TAKEOFF, LOITER, RTL, LAND}
DESCENDING = {POSCTL, ALTCTL, LAND}  # with no sticks (no RC): down at the land speed
PX4_FRAMES = (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_NED)

COM_OF_LOSS_T_S = 1.0
OFFBOARD_SIGNAL_MIN_S = 1.0  # the stream must have lasted this long before OFFBOARD
OFFBOARD_MIN_RATE_HZ = 2.0
COM_DISARM_PRFLT_S = 10.0
MIS_TAKEOFF_ALT_M = 2.5
MPC_LAND_SPEED_M_S = 0.7
LAND_DETECT_HEIGHT_M = 0.3


def mode_name(custom_mode: int) -> str:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main == MAIN_MODES["AUTO"]:
        return next((k for k, v in AUTO_SUB_MODES.items() if v == sub), f"AUTO_{sub}")
    return next((k for k, v in MAIN_MODES.items() if v == main), f"MAIN_{main}")


class SimPx4Autopilot(SimAutopilot):
    """PX4's personality over the same vehicle (see the module docstring)."""

    kind = "px4"

    def __init__(self, *args, offboard_loss_action: str = "POSCTL", **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.mode = LOITER
        self.offboard_loss_mode = POSCTL if offboard_loss_action == "POSCTL" else LOITER
        self._stream_since_s: float | None = None
        self._last_setpoint_s = -math.inf
        self._has_flown = False

    # ----------------------------------------------------------------- what it sends
    def heartbeat(self):
        guided = self.mode in (OFFBOARD, TAKEOFF, LOITER, RTL, LAND, POSCTL)
        return heartbeat_message(
            self.mav, mavlink.MAV_AUTOPILOT_PX4, self.mode, guided, self.armed, self.flying
        )

    # ----------------------------------------------------------------- modes, arming
    def mode_number(self, name: str) -> int:
        if name in AUTO_SUB_MODES:
            return px4_custom_mode(MAIN_MODES["AUTO"], AUTO_SUB_MODES[name])
        return px4_custom_mode(MAIN_MODES[name])

    @property
    def mode_label(self) -> str:
        return mode_name(self.mode)

    def offboard_signal(self) -> bool:
        """The setpoint stream is alive (> 2 Hz) and has lasted more than a second."""
        now = self.now_s
        return (
            self._stream_since_s is not None
            and now - self._last_setpoint_s <= 1.0 / OFFBOARD_MIN_RATE_HZ
            and now - self._stream_since_s >= OFFBOARD_SIGNAL_MIN_S
        )

    def set_mode(self, custom_mode: int) -> int:
        if custom_mode not in SUPPORTED:
            self.statustext("Switching to mode is currently not possible")
            return mavlink.MAV_RESULT_FAILED
        if custom_mode == OFFBOARD and not self.offboard_signal():
            self.statustext(
                "Switching to Offboard is currently not possible", mavlink.MAV_SEVERITY_CRITICAL
            )
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        if custom_mode == TAKEOFF and not self.armed:
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        if custom_mode != self.mode:
            self.mode = custom_mode
            self._hold_here()
            if custom_mode == TAKEOFF:
                s = self.vehicle.state
                self.hold_ned_m = (
                    s.position_ned_m[0],
                    s.position_ned_m[1],
                    self.home_ned_m[2] - MIS_TAKEOFF_ALT_M,
                )
        return mavlink.MAV_RESULT_ACCEPTED

    def arm(self, force: bool) -> int:
        if self.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        if not force and not self.ready:
            self.statustext("Arming denied: Resolve system health failures first")
            return mavlink.MAV_RESULT_DENIED
        if not force and self.mode == OFFBOARD and not self.offboard_signal():
            return mavlink.MAV_RESULT_DENIED
        self.armed = True
        self.armed_at_s = self.now_s
        self.flying = self._has_flown = False
        self._hold_here()
        self.statustext("Armed by external command")
        return mavlink.MAV_RESULT_ACCEPTED

    # ----------------------------------------------------------------- messages in
    def _command(self, msg) -> None:
        cmd = int(msg.command)
        p = (msg.param1, msg.param2, msg.param3)
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                result = mavlink.MAV_RESULT_UNSUPPORTED
            else:
                sub = int(p[2]) if int(p[1]) == MAIN_MODES["AUTO"] else 0
                result = self.set_mode(px4_custom_mode(int(p[1]), sub))
        elif cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            result = (
                self.set_mode(TAKEOFF) if self.armed else mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            )
        elif cmd == mavlink.MAV_CMD_NAV_LAND:
            result = self.set_mode(LAND)
        elif cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and p[0] == 0.0:
            result = self.disarm(abs(p[1] - FORCE_MAGIC) < 0.5)
        else:
            return super()._command(msg)
        self._ack(cmd, result)

    def _position_target(self, msg) -> None:
        now = self.now_s
        if now - self._last_setpoint_s > 1.0 / OFFBOARD_MIN_RATE_HZ:
            self._stream_since_s = now  # a (new) stream begins
        self._last_setpoint_s = now
        if self.mode != OFFBOARD or not self.armed:
            self.counters["setpoint_not_offboard"] += 1
            return
        target, why = decode_position_target(
            msg, self.vehicle.state, self.home_ned_m, frames=PX4_FRAMES
        )
        if target is None:
            self.counters[f"setpoint_{why}"] += 1
            return
        self.guided = GuidedTarget(target, now, is_velocity=target.kind == "velocity")
        self.hold_ned_m = None
        self.counters["setpoint_accepted"] += 1

    # ----------------------------------------------------------------- flight logic
    def tick(self) -> None:
        s = self.vehicle.state
        now = self.now_s
        height = s.height_m + self.home_ned_m[2]
        if self.armed and height > LAND_DETECT_HEIGHT_M:
            self.flying = self._has_flown = True
        if self.armed and not self._has_flown and now - self.armed_at_s > COM_DISARM_PRFLT_S:
            self.disarm(force=True, reason="auto preflight disarming")
        if self.mode == OFFBOARD and now - self._last_setpoint_s > COM_OF_LOSS_T_S:
            self.statustext("Failsafe activated", mavlink.MAV_SEVERITY_CRITICAL)
            self.counters["offboard_loss"] += 1
            self.mode = self.offboard_loss_mode
            self._hold_here()
        if (
            self.mode == TAKEOFF
            and self.hold_ned_m
            and s.position_ned_m[2] <= self.hold_ned_m[2] + 0.1
        ):
            self.set_mode(LOITER)
        self._disarm_when_landed(self.armed and self._has_flown and s.on_ground)
        self.vehicle.target = self._flight_target(s)
        self._telemetry(now)

    def _flight_target(self, s) -> FlightTarget:
        if not self.armed:
            return IDLE
        if self.mode == OFFBOARD:
            if self.guided is not None:
                return self.guided.target
        elif self.mode in DESCENDING:
            hold = self.hold_ned_m or s.position_ned_m
            vn = 1.0 * (hold[0] - s.position_ned_m[0])
            ve = 1.0 * (hold[1] - s.position_ned_m[1])
            return FlightTarget(
                "velocity",
                velocity_ned_m_s=(vn, ve, MPC_LAND_SPEED_M_S),
                yaw_mode="hold",
                yaw_rad=self.hold_yaw_rad,
            )
        elif self.mode == RTL:
            h = self.home_ned_m
            if math.hypot(h[0] - s.position_ned_m[0], h[1] - s.position_ned_m[1]) < 0.5:
                self.set_mode(LAND)
            return FlightTarget(
                "position",
                position_ned_m=(h[0], h[1], s.position_ned_m[2]),
                yaw_mode="hold",
                yaw_rad=s.yaw_rad,
            )
        if not self._has_flown and self.mode != TAKEOFF:
            return IDLE  # armed on the ground, nothing asks it to climb: spin at idle
        if self.hold_ned_m is None:
            self._hold_here()
        return FlightTarget(
            "position", position_ned_m=self.hold_ned_m, yaw_mode="hold", yaw_rad=self.hold_yaw_rad
        )
