"""A simulated ArduCopter for the MAVLink a companion uses. No sockets: ``handle(msg)`` takes
decoded messages, ``tick()`` runs the flight logic, both queue replies in ``outbox``. As
ArduCopter: custom modes, arming checks, GUIDED takeoff, SET_POSITION_TARGET_LOCAL_NED frames
and masks, the 3 s GUID_TIMEOUT, auto-disarm 10 s after arming, COMMAND_ACK, PARAM_VALUE."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

from beesight.companion.mavlink.dialect import mavlink
from beesight.sitl.autopilot import params
from beesight.sitl.autopilot.copter_tables import (
    ARMABLE_MODES,
    COPTER_MODES,
    DEFAULT_INTERVALS_S,
    MODE_NAMES,
    STREAMS,
    SUPPORTED_MODES,
)
from beesight.sitl.autopilot.guided_setpoints import decode_position_target, stopping_point
from beesight.sitl.autopilot.telemetry import encode_message, heartbeat
from beesight.sitl.vehicle.flight_controller import FlightTarget
from beesight.sitl.vehicle.simulated import IDLE, SimVehicle

GUID_TIMEOUT_S = 3.0
DISARM_DELAY_S = 10.0
LAND_SPEED_M_S = 0.5
FORCE_MAGIC = 21196


@dataclass
class GuidedTarget:
    target: FlightTarget
    received_s: float
    is_velocity: bool


class SimAutopilot:
    def __init__(
        self,
        vehicle: SimVehicle,
        system_id: int = 1,
        component_id: int = 1,
        ready_after_s: float = 2.0,
    ) -> None:
        self.vehicle = vehicle
        self.system_id = system_id
        self.component_id = component_id
        self.ready_after_s = ready_after_s
        self.mav = mavlink.MAVLink(None, system_id, component_id)
        self.mode = COPTER_MODES["STABILIZE"]
        self.armed = False
        self.armed_at_s = 0.0
        self.flying = False
        self.takeoff_alt_m: float | None = None
        self.guided: GuidedTarget | None = None
        self.hold_ned_m: tuple[float, float, float] | None = None
        self.hold_yaw_rad = vehicle.state.yaw_rad
        self.home_ned_m = vehicle.state.position_ned_m
        self.landed_since_s: float | None = None
        self.intervals_s = dict(DEFAULT_INTERVALS_S)
        self._next_send_s: dict[int, float] = {}
        self.outbox: list = []
        self.counters: Counter[str] = Counter()

    kind = "ardupilot"

    # ----------------------------------------------------------------- helpers
    def mode_number(self, name: str) -> int:
        """The custom_mode of a mode name (``LOITER``, ``LAND``, ...)."""
        return COPTER_MODES[name]

    @property
    def mode_label(self) -> str:
        return MODE_NAMES.get(self.mode, str(self.mode))

    @property
    def now_s(self) -> float:
        return self.vehicle.time_s

    @property
    def ready(self) -> bool:
        return self.now_s >= self.ready_after_s

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        self.outbox.append(self.mav.statustext_encode(severity, text[:50].encode()))

    def _ack(self, command: int, result: int) -> None:
        self.outbox.append(self.mav.command_ack_encode(command, result))
        self.counters[f"ack_{result}"] += 1

    def _for_me(self, msg) -> bool:
        target = getattr(msg, "target_system", 0)
        return target in (0, self.system_id)

    def _hold_here(self) -> None:
        s = self.vehicle.state
        braking = self.mode == COPTER_MODES["BRAKE"] and self.kind == "ardupilot"
        self.hold_ned_m = stopping_point(s.position_ned_m, s.velocity_ned_m_s, braking)
        self.hold_yaw_rad = s.yaw_rad
        self.guided = None

    # ----------------------------------------------------------------- modes, arming
    def set_mode(self, custom_mode: int) -> int:
        if custom_mode not in SUPPORTED_MODES:
            self.statustext(
                f"Mode change to {MODE_NAMES.get(custom_mode, custom_mode)} failed",
                mavlink.MAV_SEVERITY_WARNING,
            )
            return mavlink.MAV_RESULT_FAILED
        if custom_mode != self.mode:
            self.mode = custom_mode
            self._hold_here()
            if custom_mode == COPTER_MODES["LAND"]:
                self.takeoff_alt_m = None
        return mavlink.MAV_RESULT_ACCEPTED

    def arm(self, force: bool) -> int:
        if self.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        if not force:
            if not self.ready:
                self.statustext("PreArm: Need Position Estimate", mavlink.MAV_SEVERITY_CRITICAL)
                return mavlink.MAV_RESULT_FAILED
            if self.mode not in ARMABLE_MODES:
                self.statustext(
                    f"Arm: Mode not armable ({MODE_NAMES[self.mode]})",
                    mavlink.MAV_SEVERITY_CRITICAL,
                )
                return mavlink.MAV_RESULT_FAILED
        self.armed = True
        self.armed_at_s = self.now_s
        self.flying = False
        self.statustext("Arming motors")
        return mavlink.MAV_RESULT_ACCEPTED

    def disarm(self, force: bool, reason: str = "") -> int:
        if not self.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        if self.flying and not force:
            self.statustext("Disarm refused: flying", mavlink.MAV_SEVERITY_WARNING)
            return mavlink.MAV_RESULT_DENIED
        self.armed = False
        self.flying = False
        self.takeoff_alt_m = None
        self.guided = None
        self.statustext(f"Disarming motors{': ' + reason if reason else ''}")
        return mavlink.MAV_RESULT_ACCEPTED

    def takeoff(self, alt_m: float) -> int:
        if self.mode != COPTER_MODES["GUIDED"] or not self.armed or self.flying:
            return mavlink.MAV_RESULT_FAILED
        if not (math.isfinite(alt_m) and 0.2 <= alt_m <= 100.0):
            return mavlink.MAV_RESULT_DENIED
        s = self.vehicle.state
        self.takeoff_alt_m = alt_m
        self.flying = True
        self.guided = None
        self.hold_ned_m = (s.position_ned_m[0], s.position_ned_m[1], self.home_ned_m[2] - alt_m)
        self.hold_yaw_rad = s.yaw_rad
        self.statustext(f"Takeoff to {alt_m:.1f} m")
        return mavlink.MAV_RESULT_ACCEPTED

    # ----------------------------------------------------------------- messages in
    def handle(self, msg) -> None:
        kind = msg.get_type()
        self.counters[f"rx_{kind}"] += 1
        if kind == "HEARTBEAT":
            return
        if not self._for_me(msg):
            self.counters["not_for_me"] += 1
            return
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(msg)
        elif kind == "SET_MODE":
            if not msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                result = mavlink.MAV_RESULT_UNSUPPORTED
            else:
                result = self.set_mode(int(msg.custom_mode))
            self._ack(mavlink.MAVLINK_MSG_ID_SET_MODE, result)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._position_target(msg)
        elif kind == "REQUEST_DATA_STREAM":
            rate = msg.req_message_rate if msg.start_stop else 0
            ids = (
                STREAMS.get(msg.req_stream_id, ())
                if msg.req_stream_id
                else tuple(i for v in STREAMS.values() for i in v)
            )
            for i in ids:
                self._set_interval(i, 1.0 / rate if rate > 0 else None)
        elif kind == "PARAM_REQUEST_READ":
            self.outbox.extend(params.answer(self, msg))
        else:
            self.counters["ignored"] += 1

    def _set_interval(self, msg_id: int, interval_s: float | None) -> None:
        if interval_s is None:
            self.intervals_s.pop(msg_id, None)
        else:
            self.intervals_s[msg_id] = interval_s
            self._next_send_s[msg_id] = self.now_s

    def _command(self, msg) -> None:
        cmd = int(msg.command)
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        p7 = msg.param7 if msg.get_type() == "COMMAND_LONG" else float(msg.z)
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            force = abs(p[1] - FORCE_MAGIC) < 0.5
            if p[0] == 1.0:
                result = self.arm(force)
            elif p[0] == 0.0:
                result = self.disarm(force)
            else:
                result = mavlink.MAV_RESULT_DENIED
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                result = mavlink.MAV_RESULT_UNSUPPORTED
            else:
                result = self.set_mode(int(p[1]))
        elif cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            result = self.takeoff(float(p7))
        elif cmd == mavlink.MAV_CMD_NAV_LAND:
            result = self.set_mode(COPTER_MODES["LAND"])
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, interval_us = int(p[0]), p[1]
            if msg_id not in DEFAULT_INTERVALS_S:
                result = mavlink.MAV_RESULT_FAILED
            else:
                if interval_us < 0:
                    self._set_interval(msg_id, None)
                elif interval_us == 0:
                    self._set_interval(msg_id, DEFAULT_INTERVALS_S[msg_id])
                else:
                    self._set_interval(msg_id, max(interval_us * 1e-6, 0.002))
                result = mavlink.MAV_RESULT_ACCEPTED
        elif cmd == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = int(p[0])
            interval = self.intervals_s.get(msg_id)
            self.outbox.append(
                self.mav.message_interval_encode(msg_id, int(interval * 1e6) if interval else -1)
            )
            result = mavlink.MAV_RESULT_ACCEPTED
        elif cmd in (
            mavlink.MAV_CMD_REQUEST_MESSAGE,
            mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
        ):
            msg_id = (
                int(p[0])
                if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE
                else mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
            )
            out = self._message(msg_id)
            if out is None:
                result = mavlink.MAV_RESULT_FAILED
            else:
                self.outbox.append(out)
                result = mavlink.MAV_RESULT_ACCEPTED
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        self._ack(cmd, result)

    def _stop(self, why: str) -> None:
        """As ArduCopter does with a setpoint it cannot use: stop and hold."""
        self.counters[f"setpoint_{why}"] += 1
        if self.flying:
            self._hold_here()

    def _position_target(self, msg) -> None:
        if abs(msg.vx) + abs(msg.vy) + abs(msg.vz) > 1e-6:
            self.counters["rx_moving_setpoint"] += 1  # not a stop (the fault matrix reads it)
        if self.mode != COPTER_MODES["GUIDED"]:
            self.counters["setpoint_not_guided"] += 1
            return
        if not self.armed or not self.flying or self.takeoff_alt_m is not None:
            self.counters["setpoint_not_flying"] += 1
            return
        target, why = decode_position_target(msg, self.vehicle.state, self.home_ned_m)
        if target is None:
            return self._stop(why)
        self.guided = GuidedTarget(target, self.now_s, is_velocity=target.kind == "velocity")
        self.hold_ned_m = None
        self.counters["setpoint_accepted"] += 1

    # ----------------------------------------------------------------- flight logic
    def _disarm_when_landed(self, landed: bool) -> None:
        """Disarm after 1 s on the ground in a landing (``landed``: true this tick)."""
        if not landed:
            self.landed_since_s = None
        elif self.landed_since_s is None:
            self.landed_since_s = self.now_s
        elif self.now_s - self.landed_since_s > 1.0:
            self.disarm(force=True, reason="landed")

    def update_target(self) -> None:
        """Hand the vehicle what it flies now (after messages changed it between ticks)."""
        self.vehicle.target = self._flight_target(self.vehicle.state)

    def tick(self) -> None:
        """Run the flight logic at the vehicle's current time and queue due telemetry."""
        s = self.vehicle.state
        now = self.now_s
        if self.armed and not self.flying and now - self.armed_at_s > DISARM_DELAY_S:
            self.disarm(force=True, reason="auto disarm (no takeoff)")
        takeoff_done = (
            self.takeoff_alt_m is not None
            and s.height_m >= -self.home_ned_m[2] + self.takeoff_alt_m - 0.1
        )
        if self.flying and takeoff_done:
            self.takeoff_alt_m = None
            self.statustext("Takeoff complete")
        self._disarm_when_landed(self.flying and self.mode == COPTER_MODES["LAND"] and s.on_ground)
        if (
            self.guided is not None
            and self.guided.is_velocity
            and now - self.guided.received_s > GUID_TIMEOUT_S
        ):
            self.counters["guided_timeout"] += 1
            self._hold_here()
        self.vehicle.target = self._flight_target(s)
        self._telemetry(now)

    def _flight_target(self, s) -> FlightTarget:
        if not self.armed or not self.flying:
            return IDLE
        pn, pe, pd = s.position_ned_m
        if self.mode == COPTER_MODES["LAND"]:
            hold = self.hold_ned_m or s.position_ned_m
            vn = 1.0 * (hold[0] - pn)
            ve = 1.0 * (hold[1] - pe)
            return FlightTarget(
                "velocity",
                velocity_ned_m_s=(vn, ve, LAND_SPEED_M_S),
                yaw_mode="hold",
                yaw_rad=self.hold_yaw_rad,
            )
        if self.mode == COPTER_MODES["RTL"]:
            h = self.home_ned_m
            if math.hypot(h[0] - pn, h[1] - pe) < 0.5:
                self.set_mode(COPTER_MODES["LAND"])
            return FlightTarget(
                "position", position_ned_m=(h[0], h[1], pd), yaw_mode="hold", yaw_rad=s.yaw_rad
            )
        if self.mode == COPTER_MODES["GUIDED"] and self.guided is not None:
            return self.guided.target
        if self.hold_ned_m is None:
            self._hold_here()
        return FlightTarget(
            "position", position_ned_m=self.hold_ned_m, yaw_mode="hold", yaw_rad=self.hold_yaw_rad
        )

    # ----------------------------------------------------------------- messages out
    def _telemetry(self, now: float) -> None:
        for msg_id, interval in self.intervals_s.items():
            due = self._next_send_s.get(msg_id, now)
            if now + 1e-9 >= due:
                out = self._message(msg_id)
                if out is not None:
                    self.outbox.append(out)
                self._next_send_s[msg_id] = max(due + interval, now)

    def heartbeat(self):
        return heartbeat(self)

    def _message(self, msg_id: int):
        return encode_message(self, msg_id)
