"""The MAVLink link to the autopilot (ArduPilot or PX4), with pymavlink over udp, tcp or
serial. The only place that speaks MAVLink on the companion side.

Non-blocking: ``poll()`` reads whatever arrived and updates :class:`AutopilotState`; the
control loop decides what to send. Only messages from the configured autopilot system and
component are acted on; others are counted.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from companion.mavlink import mavlink, mavutil
from companion.settings import LinkConfig
from companion.signing import SigningClock, enable_signing, load_key
from companion.tlog import TlogWriter
from control.types import VelocitySetpoint
from vision.errors import BeesightError
from vision.types import BodyRates

log = logging.getLogger("beesight.link")

ARDUCOPTER_MODES = {
    "STABILIZE": 0,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "LAND": 9,
    "POSHOLD": 16,
    "BRAKE": 17,
}
PX4_MAIN_MODES = {"POSCTL": 3, "AUTO": 4, "OFFBOARD": 6}
PX4_AUTO_SUB = {"LOITER": 3, "LAND": 6}
VELOCITY_YAW_RATE_MASK = 0x05C7


class LinkError(BeesightError):
    """The autopilot cannot be reached or refused a command."""


class Autopilot(enum.Enum):
    ARDUPILOT = "ardupilot"
    PX4 = "px4"
    OTHER = "other"


@dataclass
class AutopilotState:
    kind: Autopilot = Autopilot.OTHER
    custom_mode: int = -1
    mode: str = "UNKNOWN"
    armed: bool = False
    last_heartbeat_s: float = -math.inf
    last_position_s: float = -math.inf
    height_m: float | None = None
    position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rates: BodyRates | None = None  # the latest ATTITUDE's
    # sums of the ATTITUDE rates since the last take_mean_rates(): derotation wants the mean
    # rotation over a frame interval, not the rate at its end
    rates_sum: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rates_count: int = 0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    statustexts: list[str] = field(default_factory=list)

    def add_rates(self, rates: BodyRates) -> None:
        """An ATTITUDE message's rates: the latest, and one more in the running mean."""
        self.rates = rates
        self.rates_sum = (
            self.rates_sum[0] + rates.roll_rad_s,
            self.rates_sum[1] + rates.pitch_rad_s,
            self.rates_sum[2] + rates.yaw_rad_s,
        )
        self.rates_count += 1

    def take_mean_rates(self) -> BodyRates | None:
        """The mean body rates since the last call (the latest when no ATTITUDE came since,
        None before the first); restarts the mean."""
        if self.rates_count == 0:
            return self.rates
        n = self.rates_count
        mean = BodyRates(*(v / n for v in self.rates_sum))
        self.rates_sum, self.rates_count = (0.0, 0.0, 0.0), 0
        return mean

    def body_velocity_m_s(self) -> tuple[float, float, float]:
        """The NED velocity estimate in the body frame (FRD), from the latest attitude."""
        vn, ve, vd = self.velocity_ned_m_s
        cr, sr = math.cos(self.roll_rad), math.sin(self.roll_rad)
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        cy, sy = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        # rows of R_world_from_body^T (ZYX Euler)
        fwd = cy * cp * vn + sy * cp * ve - sp * vd
        right = (cy * sp * sr - sy * cr) * vn + (sy * sp * sr + cy * cr) * ve + cp * sr * vd
        down = (cy * sp * cr + sy * sr) * vn + (sy * sp * cr - cy * sr) * ve + cp * cr * vd
        return fwd, right, down

    @property
    def engaged_mode(self) -> bool:
        """In the mode where the companion may command: GUIDED or OFFBOARD."""
        return self.mode in ("GUIDED", "OFFBOARD")


def _mode_name(kind: Autopilot, custom_mode: int) -> str:
    if kind is Autopilot.ARDUPILOT:
        for name, number in ARDUCOPTER_MODES.items():
            if number == custom_mode:
                return name
        return f"MODE{custom_mode}"
    if kind is Autopilot.PX4:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        for name, number in PX4_MAIN_MODES.items():
            if number == main and name != "AUTO":
                return name
        if main == PX4_MAIN_MODES["AUTO"]:
            for name, number in PX4_AUTO_SUB.items():
                if number == sub:
                    return name
        return f"PX4_{main}_{sub}"
    return f"MODE{custom_mode}"


class MavlinkLink:
    def __init__(
        self,
        url: str,
        cfg: LinkConfig,
        clock: Callable[[], float] = time.monotonic,
        tlog_path: Path | None = None,
    ) -> None:
        self.url = url
        self.cfg = cfg
        self.clock = clock
        try:
            self.conn = mavutil.mavlink_connection(
                url,
                source_system=cfg.source_system,
                source_component=cfg.source_component,
                autoreconnect=True,
            )
        except Exception as exc:
            raise LinkError(f"cannot open MAVLink link {url!r}: {exc}") from None
        self.state = AutopilotState()
        self.counters: Counter[str] = Counter()
        self.tlog = TlogWriter(tlog_path, epoch_us=0) if tlog_path else None
        self._signing_clock = None
        if cfg.signing_key_file:
            key = load_key(cfg.signing_key_file)
            self._signing_clock = SigningClock(cfg.signing_key_file)
            enable_signing(
                self.conn.mav,
                key,
                self._signing_clock.initial(),
                link_id=cfg.source_component,
                require_signed=cfg.require_signed,
            )
        self._acks: dict[int, int] = {}
        self._last_own_heartbeat = -math.inf

    # ------------------------------------------------------------ sending
    def _send(self, msg) -> None:
        packet = msg.pack(self.conn.mav)
        self.conn.write(packet)
        if self.tlog is not None:
            self.tlog.write(time.time(), packet)

    def heartbeat(self, force: bool = False) -> None:
        """Our own HEARTBEAT, at most once a second unless forced."""
        now = self.clock()
        if force or now - self._last_own_heartbeat >= 1.0:
            self._last_own_heartbeat = now
            self._send(
                self.conn.mav.heartbeat_encode(
                    mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                    mavlink.MAV_AUTOPILOT_INVALID,
                    0,
                    0,
                    mavlink.MAV_STATE_ACTIVE,
                )
            )

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_NOTICE) -> None:
        self._send(self.conn.mav.statustext_encode(severity, f"beesight: {text}"[:50].encode()))

    def command(self, command: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self._acks.pop(command, None)
        self._send(
            self.conn.mav.command_long_encode(
                self.cfg.target_system, self.cfg.target_component, command, 0, *p
            )
        )

    def command_ack(
        self, command: int, *params: float, timeout_s: float = 5.0, attempts: int = 5
    ) -> int:
        """Send a command and wait for its COMMAND_ACK, resending (with the MAVLink
        confirmation count) when a lossy link ate it or its ACK; the MAV_RESULT."""
        p = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(attempts):
            self._acks.pop(command, None)
            self._send(
                self.conn.mav.command_long_encode(
                    self.cfg.target_system, self.cfg.target_component, command, confirmation, *p
                )
            )
            deadline = self.clock() + timeout_s / attempts
            while self.clock() < deadline:
                self.poll(block_s=0.05)
                if command in self._acks:
                    return self._acks.pop(command)
        raise LinkError(
            f"no COMMAND_ACK for command {command} after {attempts} tries in {timeout_s:g} s"
        )

    def request_streams(self) -> None:
        for msg_id, rate in (
            (mavlink.MAVLINK_MSG_ID_ATTITUDE, self.cfg.attitude_rate_hz),
            (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, self.cfg.position_rate_hz),
        ):
            self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate)

    def mode_command(self, name: str) -> tuple[int, ...]:
        """MAV_CMD_DO_SET_MODE parameters for a mode name on this autopilot."""
        flag = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.state.kind is Autopilot.PX4:
            if name in PX4_MAIN_MODES:
                return (flag, PX4_MAIN_MODES[name], 0)
            if name in PX4_AUTO_SUB:
                return (flag, PX4_MAIN_MODES["AUTO"], PX4_AUTO_SUB[name])
        elif name in ARDUCOPTER_MODES:
            return (flag, ARDUCOPTER_MODES[name])
        raise LinkError(f"mode {name!r} is unknown for {self.state.kind.value}")

    def set_mode(self, name: str, wait: bool = True) -> int | None:
        params = self.mode_command(name)
        if not wait:
            self.command(mavlink.MAV_CMD_DO_SET_MODE, *params)
            return None
        return self.command_ack(mavlink.MAV_CMD_DO_SET_MODE, *params)

    def send_velocity(self, sp: VelocitySetpoint) -> None:
        """A body-frame velocity + yaw-rate setpoint in the frame this autopilot rotates by
        yaw only: ArduPilot MAV_FRAME_BODY_OFFSET_NED, PX4 MAV_FRAME_BODY_NED."""
        frame = (
            mavlink.MAV_FRAME_BODY_NED
            if self.state.kind is Autopilot.PX4
            else mavlink.MAV_FRAME_BODY_OFFSET_NED
        )
        boot_ms = int(self.clock() * 1000) & 0xFFFFFFFF
        self._send(
            self.conn.mav.set_position_target_local_ned_encode(
                boot_ms,
                self.cfg.target_system,
                self.cfg.target_component,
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
        )
        self.counters["setpoints"] += 1

    # ------------------------------------------------------------ receiving
    def poll(self, block_s: float = 0.0) -> int:
        """Process everything waiting (waiting up to ``block_s`` for the first message)."""
        n = 0
        first = True
        while True:
            try:
                # pymavlink's timeout=0 returns before reading anything: pass None instead
                wait = first and block_s > 0
                msg = self.conn.recv_match(blocking=wait, timeout=block_s if wait else None)
            except Exception as exc:  # pymavlink raises on some malformed input
                self.counters["bad_signature" if "signature" in str(exc) else "decode_error"] += 1
                log.debug("decode error: %s", exc)
                break
            first = False
            if msg is None:
                break
            n += 1
            self._handle(msg)
        return n

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            self.counters["bad_signature" if "signature" in reason else "bad_data"] += 1
            return
        if self.tlog is not None:
            self.tlog.write(time.time(), msg.get_msgbuf())
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (
            self.cfg.target_system,
            self.cfg.target_component,
        ):
            self.counters["foreign"] += 1
            return
        st = self.state
        now = self.clock()
        if kind == "HEARTBEAT":
            if msg.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER):
                return
            st.kind = {
                mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: Autopilot.ARDUPILOT,
                mavlink.MAV_AUTOPILOT_PX4: Autopilot.PX4,
            }.get(msg.autopilot, Autopilot.OTHER)
            st.custom_mode = msg.custom_mode
            st.mode = _mode_name(st.kind, msg.custom_mode)
            st.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            st.last_heartbeat_s = now
        elif kind == "ATTITUDE":
            vals = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
            if all(math.isfinite(v) for v in vals):
                st.add_rates(BodyRates(*vals))
                st.roll_rad, st.pitch_rad, st.yaw_rad = msg.roll, msg.pitch, msg.yaw
            else:
                self.counters["nan_attitude"] += 1
        elif kind == "LOCAL_POSITION_NED":
            if all(math.isfinite(v) for v in (msg.z, msg.vx, msg.vy, msg.vz)):
                st.height_m = -msg.z
                st.position_ned_m = (msg.x, msg.y, msg.z)
                st.velocity_ned_m_s = (msg.vx, msg.vy, msg.vz)
                st.last_position_s = now
        elif kind == "COMMAND_ACK":
            self._acks[msg.command] = msg.result
        elif kind == "STATUSTEXT":
            st.statustexts.append(msg.text)
            del st.statustexts[:-20]

    # ------------------------------------------------------------ waits
    def wait_heartbeat(self, timeout_s: float | None = None) -> AutopilotState:
        timeout_s = self.cfg.connect_timeout_s if timeout_s is None else timeout_s
        deadline = self.clock() + timeout_s
        while self.clock() < deadline:
            self.heartbeat()
            self.poll(block_s=0.1)
            if self.state.last_heartbeat_s > -math.inf:
                log.info(
                    "autopilot %s (system %d) in %s",
                    self.state.kind.value,
                    self.cfg.target_system,
                    self.state.mode,
                )
                return self.state
        raise LinkError(
            f"no HEARTBEAT from system {self.cfg.target_system} on {self.url} "
            f"within {timeout_s:g} s"
        )

    def heartbeat_age_s(self) -> float:
        return self.clock() - self.state.last_heartbeat_s

    def position_ok(self, max_age_s: float = 1.0) -> bool:
        return self.clock() - self.state.last_position_s <= max_age_s

    def close(self) -> None:
        if self._signing_clock is not None:
            self._signing_clock.persist(self.conn.mav.signing.timestamp)
        self.conn.close()
        if self.tlog is not None:
            self.tlog.close()
