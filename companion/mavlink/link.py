"""The MAVLink link to the autopilot (ArduPilot or PX4). The only place that speaks MAVLink
on the companion side.

The link encodes and parses MAVLink 2 itself (pymavlink's generated dialect) over a byte
:class:`~companion.mavlink.transport.Transport`: a udp / tcp / serial connection on a board, an
in-memory pipe in the lockstep SITL; it cannot tell which. Every packet it sends advances
the MAVLink sequence number, as ``MAVLink.send`` does (pymavlink's ``msg.pack`` alone does
not), so a ground station's link-loss figures mean something.

Non-blocking: ``poll()`` reads whatever arrived and updates :class:`AutopilotState`; the
control loop decides what to send. Only messages from the configured autopilot system and
component are acted on; others are counted. Gaps in the autopilot's sequence numbers are
counted as lost packets.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import Counter
from pathlib import Path

from beesight.companion.clock import Clock, MonotonicClock
from beesight.companion.mavlink.autopilot_state import AutopilotState, BootTime
from beesight.companion.mavlink.dialect import mavlink, velocity_target
from beesight.companion.mavlink.link_streams import StreamUpkeep
from beesight.companion.mavlink.modes import Autopilot, mode_numbers
from beesight.companion.mavlink.signing import LinkSigning
from beesight.companion.mavlink.tlog import TlogWriter
from beesight.companion.mavlink.transport import Transport, open_transport_retrying
from beesight.companion.settings import LinkConfig
from beesight.config.errors import BeesightError
from beesight.control.types import VelocitySetpoint

log = logging.getLogger("beesight.link")

AUTOPILOTS = {
    mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: Autopilot.ARDUPILOT,
    mavlink.MAV_AUTOPILOT_PX4: Autopilot.PX4,
}
MODE_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_DO_SET_MODE,
        mavlink.MAV_CMD_NAV_LAND,
        mavlink.MAV_CMD_NAV_TAKEOFF,
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    }
)  # commands that move the vehicle or change its mode: refused after a pilot takeover


class LinkError(BeesightError):
    """The autopilot cannot be reached or refused a command."""


class MavlinkLink(StreamUpkeep):
    def __init__(
        self,
        transport: Transport,
        cfg: LinkConfig,
        clock: Clock | None = None,
        tlog_path: Path | None = None,
        url: str = "",
    ) -> None:
        self.url = url
        self.cfg = cfg
        self.clock = clock or MonotonicClock()
        self.transport = transport
        self.mav = mavlink.MAVLink(None, cfg.source_system, cfg.source_component)
        self.mav.robust_parsing = True
        self.state = AutopilotState()
        self.boot_time = BootTime()
        self.counters: Counter[str] = Counter()
        self.tlog = TlogWriter(tlog_path, epoch_us=0) if tlog_path else None
        self.signing = (
            LinkSigning(
                self.mav, cfg.signing_key_file, cfg.source_component, not cfg.accept_unsigned
            )
            if cfg.signing_key_file
            else None
        )
        self._acks: dict[int, int] = {}
        self._last_own_heartbeat = -math.inf
        self._rx_seq: int | None = None
        self._send_lock = threading.RLock()
        self._last_stream_request_s = -math.inf
        self._reboots_handled = 0
        self._link_returned = False
        self.params: dict[str, tuple[float, int]] = {}  # PARAM_VALUE: (raw value, type)
        self.heartbeat_listeners: list = []  # called with the state after each HEARTBEAT
        # the command gate (the vehicle guard's): moving setpoints only while the vehicle is
        # ours, no mode / land / take-off / arm command once the pilot took over
        self.may_move = lambda: True
        self.may_change_mode = lambda: True
        self.interrupt = lambda: None  # called in every wait: raises to abandon it (a signal)

    @classmethod
    def open(
        cls,
        url: str,
        cfg: LinkConfig,
        clock: Clock | None = None,
        tlog_path: Path | None = None,
    ) -> MavlinkLink:
        """A link over the udp / tcp / serial connection that ``url`` names (a refused one is
        tried again for ``connect_timeout_s``: :func:`open_transport_retrying`)."""
        try:
            transport = open_transport_retrying(
                url, cfg.source_system, cfg.source_component, cfg.connect_timeout_s
            )
        except Exception as exc:
            raise LinkError(f"cannot open MAVLink link {url!r}: {exc}") from None
        return cls(transport, cfg, clock, tlog_path, url=url)

    # ------------------------------------------------------------ sending
    def _send(self, msg) -> None:
        """Encode with the next sequence number and send (pymavlink's ``MAVLink.send``
        without its file)."""
        with self._send_lock:  # the setpoint stream's timer sends from its own thread
            packet = msg.pack(self.mav)
            self.mav.seq = (self.mav.seq + 1) % 256
            self.transport.write(packet)
            self.counters["tx"] += 1
            if self.tlog is not None:
                self.tlog.write(self.clock.unix_s(), packet)

    def heartbeat(self, force: bool = False) -> None:
        """Our own HEARTBEAT, at most once a second unless forced."""
        now = self.clock.now()
        if force or now - self._last_own_heartbeat >= 1.0:
            self._last_own_heartbeat = now
            self._send(
                self.mav.heartbeat_encode(
                    mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                    mavlink.MAV_AUTOPILOT_INVALID,
                    0,
                    0,
                    mavlink.MAV_STATE_ACTIVE,
                )
            )

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_NOTICE) -> None:
        self._send(self.mav.statustext_encode(severity, f"beesight: {text}"[:50].encode()))

    def _gate(self, command: int) -> None:
        if command in MODE_COMMANDS and not self.may_change_mode():
            self.counters["command_refused"] += 1
            raise LinkError(f"command {command} not sent: the pilot took over")

    def command(self, command: int, *params: float) -> None:
        self._gate(command)
        p = list(params) + [0.0] * (7 - len(params))
        self._acks.pop(command, None)
        self._send(
            self.mav.command_long_encode(
                self.cfg.target_system, self.cfg.target_component, command, 0, *p
            )
        )

    def command_ack(
        self, command: int, *params: float, timeout_s: float = 5.0, attempts: int = 10
    ) -> int:
        """Send a command and wait for its COMMAND_ACK, resending (with the MAVLink
        confirmation count) when a lossy link ate it or its ACK; the MAV_RESULT. Every 0.5 s
        by default, MAVSDK's command timeout (``MavlinkCommandSender``): at 30% loss each way
        a try fails half the time, and ten fail together once in a thousand commands."""
        self._gate(command)
        p = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(attempts):
            self._acks.pop(command, None)
            self._send(
                self.mav.command_long_encode(
                    self.cfg.target_system, self.cfg.target_component, command, confirmation, *p
                )
            )
            deadline = self.clock.now() + timeout_s / attempts
            while self.clock.now() < deadline:
                self.interrupt()
                self.poll(block_s=0.05)
                if command in self._acks:
                    return self._acks.pop(command)
        raise LinkError(
            f"no COMMAND_ACK for command {command} after {attempts} tries in {timeout_s:g} s"
        )

    def request_param(self, name: str) -> None:
        """PARAM_REQUEST_READ by name (param_index -1); the answer lands in ``params``."""
        self._send(
            self.mav.param_request_read_encode(
                self.cfg.target_system, self.cfg.target_component, name.encode(), -1
            )
        )

    def request_heartbeat(self) -> None:
        """Ask for a HEARTBEAT now (MAV_CMD_REQUEST_MESSAGE, id 0), so an accepted mode change
        or arming is confirmed in one round trip rather than at the next 1 Hz heartbeat.
        ArduPilot maps it to MSG_HEARTBEAT (``GCS_MAVLINK::mavlink_id_to_ap_message_id``,
        libraries/GCS_MAVLink/GCS_Common.cpp). Not waited for: where an autopilot ignores
        it, the 1 Hz heartbeat still confirms."""
        self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HEARTBEAT)

    def persist_signing(self) -> None:
        """Save the signing timestamp (ahead of use) every PERSIST_EVERY_S; called by the
        mission's upkeep timer."""
        if self.signing is not None:
            self.signing.upkeep(self.clock.now())

    def mode_command(self, name: str) -> tuple[int, ...]:
        """MAV_CMD_DO_SET_MODE parameters for a mode name on this autopilot."""
        numbers = mode_numbers(self.state.kind, name)
        if numbers is not None:
            return (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *numbers)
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
        moving = sp.forward_m_s or sp.right_m_s or sp.down_m_s or sp.yaw_rate_rad_s
        if moving and not self.may_move():
            self.counters["setpoint_refused"] += 1
            return
        frame = (
            mavlink.MAV_FRAME_BODY_NED
            if self.state.kind is Autopilot.PX4
            else mavlink.MAV_FRAME_BODY_OFFSET_NED
        )
        boot_ms = int(self.clock.now() * 1000) & 0xFFFFFFFF
        target = (self.cfg.target_system, self.cfg.target_component)
        self._send(velocity_target(self.mav, sp, frame=frame, boot_ms=boot_ms, target=target))
        self.counters["setpoints"] += 1

    # ------------------------------------------------------------ receiving
    def poll(self, block_s: float = 0.0) -> int:
        """Process everything waiting (waiting up to ``block_s`` for something to arrive)."""
        data = self.transport.read()
        if not data and block_s > 0:
            self.transport.wait(block_s)
            data = self.transport.read()
        if not data:
            return 0
        signing = self.mav.signing
        rejected0 = signing.reject_count  # one per refused packet (enable_signing)
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raises on some malformed input even when robust
            self.counters["decode_error"] += 1
            log.debug("decode error: %s", exc)
            msgs = []
        bad_signatures = signing.reject_count - rejected0
        self.counters["bad_signature"] += bad_signatures
        n = 0
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                if bad_signatures > 0:  # counted above, from pymavlink's signing counters
                    bad_signatures -= 1
                else:
                    self.counters["bad_data"] += 1
                continue
            n += 1
            self._handle(msg)
        return n

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        now = self.clock.now()
        if self.tlog is not None:
            self.tlog.write(self.clock.unix_s(), msg.get_msgbuf())
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (
            self.cfg.target_system,
            self.cfg.target_component,
        ):
            self.counters["foreign"] += 1
            return
        self.counters["rx"] += 1
        seq = msg.get_seq()
        if self._rx_seq is not None:
            self.counters["rx_lost"] += (seq - self._rx_seq - 1) % 256
        self._rx_seq = seq
        st = self.state
        if kind == "HEARTBEAT":
            if msg.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER):
                return
            if now - st.last_heartbeat_s > self.cfg.heartbeat_timeout_s:
                self._link_returned = st.last_heartbeat_s > -math.inf
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            st.on_heartbeat(
                AUTOPILOTS.get(msg.autopilot, Autopilot.OTHER), msg.custom_mode, armed, now
            )
            for listener in self.heartbeat_listeners:
                listener(st)
        elif kind == "ATTITUDE":
            boot_s = msg.time_boot_ms / 1000.0
            rates = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
            if st.on_attitude(boot_s, (msg.roll, msg.pitch, msg.yaw), rates, now):
                self.boot_time.observe(boot_s, now)
            else:
                self.counters["nan_attitude"] += 1
        elif kind == "LOCAL_POSITION_NED":
            pos, vel = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
            st.on_local_position(pos, vel, now, msg.time_boot_ms / 1000.0)
        elif kind == "GLOBAL_POSITION_INT":
            if msg.lat or msg.lon:  # 0/0: no fix yet
                st.on_global_position(msg.lat * 1e-7, msg.lon * 1e-7)
        elif kind == "COMMAND_ACK":
            self._acks[msg.command] = msg.result
        elif kind == "STATUSTEXT":
            st.on_statustext(msg.text)
        elif kind == "PARAM_VALUE":
            self.params[msg.param_id] = (float(msg.param_value), int(msg.param_type))

    # ------------------------------------------------------------ waits
    def wait_heartbeat(self, timeout_s: float | None = None) -> AutopilotState:
        timeout_s = self.cfg.connect_timeout_s if timeout_s is None else timeout_s
        deadline = self.clock.now() + timeout_s
        asked_s = -math.inf
        while self.clock.now() < deadline:
            self.interrupt()
            self.heartbeat()
            if self.clock.now() - asked_s >= 0.5:  # rather than wait up to 1 s for it
                asked_s = self.clock.now()
                self.request_heartbeat()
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
        return self.clock.now() - self.state.last_heartbeat_s

    def position_ok(self, max_age_s: float = 1.0) -> bool:
        return self.clock.now() - self.state.last_position_s <= max_age_s

    def to_boot_s(self, local_s: float) -> float | None:
        """A time on our clock as the autopilot's boot time (None before any ATTITUDE)."""
        return self.boot_time.to_boot_s(local_s)

    def close(self) -> None:
        if self.signing is not None:
            self.signing.close()
        self.transport.close()
        if self.tlog is not None:
            self.tlog.close()
