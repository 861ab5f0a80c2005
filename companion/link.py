"""The MAVLink link to the autopilot (ArduPilot or PX4). The only place that speaks MAVLink
on the companion side.

The link encodes and parses MAVLink 2 itself (pymavlink's generated dialect) over a byte
:class:`~companion.transport.Transport`: a udp / tcp / serial connection on a board, an
in-memory pipe in the lockstep SITL; it cannot tell which. Every packet it sends advances
the MAVLink sequence number, as ``MAVLink.send`` does (pymavlink's ``msg.pack`` alone does
not), so a ground station's link-loss figures mean something.

Non-blocking: ``poll()`` reads whatever arrived and updates :class:`AutopilotState`; the
control loop decides what to send. Only messages from the configured autopilot system and
component are acted on; others are counted. Gaps in the autopilot's sequence numbers are
counted as lost packets.

Times: the autopilot stamps ATTITUDE with its ``time_boot_ms``. The link maps that onto its
own clock (the offset is the smallest arrival-minus-boot time seen, i.e. the least-delayed
message, allowed to drift 100 ppm; a boot time that goes back means the autopilot rebooted
and restarts the mapping), so the loop can average the body rates over exactly the interval
between two frames.
"""

from __future__ import annotations

import enum
import logging
import math
import threading
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path

from beesight.companion.clock import Clock, MonotonicClock
from beesight.companion.mavlink import mavlink
from beesight.companion.settings import LinkConfig
from beesight.companion.signing import (
    PERSIST_AHEAD_S,
    PERSIST_EVERY_S,
    SigningClock,
    enable_signing,
    load_key,
)
from beesight.companion.tlog import TlogWriter
from beesight.companion.transport import Transport, open_transport
from beesight.config.errors import BeesightError
from beesight.control.types import VelocitySetpoint
from beesight.vision.types import BodyRates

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
# PX4's custom_mode: main mode << 16 | sub mode << 24 (px4_custom_mode.h)
PX4_MAIN_MODES = {
    "MANUAL": 1,
    "ALTCTL": 2,
    "POSCTL": 3,
    "AUTO": 4,
    "ACRO": 5,
    "OFFBOARD": 6,
    "STABILIZED": 7,
}
PX4_AUTO_SUB = {"TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6}
VELOCITY_YAW_RATE_MASK = 0x05C7
RATE_HISTORY = 400  # ATTITUDE samples kept: 8 s at 50 Hz
STREAM_STALE_S = 1.0  # no ATTITUDE this long while heartbeats come: ask again
STREAM_RETRY_S = 1.0
BOOT_DRIFT_PER_S = 1e-4  # how fast the boot-time offset may grow (clock drift, 100 ppm)


def mean_over_interval(samples, t0: float, t1: float) -> tuple[float, float, float]:
    """Time-mean of piecewise-linear samples ``(t, a, b, c)`` (ascending t) over [t0, t1],
    holding the first and last values beyond the samples. Pure; walks only the samples at
    and after the interval's start, from the newest end (a frame interval is ~5 of them)."""
    inside = []  # samples within (t0, t1), newest first, and the ones that bracket it
    after = before = None
    for p in reversed(samples):
        if p[0] >= t1:
            after = p
        elif p[0] > t0:
            inside.append(p)
        else:
            before = p
            break
    inside.reverse()
    first = before or (inside[0] if inside else after)
    last = after or (inside[-1] if inside else before)
    pts = [(t0, *_lerp(before, inside[0] if inside else after, t0, first))]
    pts += inside
    pts.append((t1, *_lerp(inside[-1] if inside else before, after, t1, last)))
    acc0 = acc1 = acc2 = 0.0
    for (ta, a0, a1, a2), (tb, b0, b1, b2) in zip(pts, pts[1:], strict=False):
        half_dt = 0.5 * (tb - ta)
        acc0 += (a0 + b0) * half_dt
        acc1 += (a1 + b1) * half_dt
        acc2 += (a2 + b2) * half_dt
    span = t1 - t0
    return acc0 / span, acc1 / span, acc2 / span


def _lerp(a, b, t: float, fallback) -> tuple[float, float, float]:
    """The value at t between samples a and b (either may be None: hold the other)."""
    if a is None or b is None or b[0] <= a[0]:
        p = a or b or fallback
        return p[1], p[2], p[3]
    w = (t - a[0]) / (b[0] - a[0])
    return a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2]), a[3] + w * (b[3] - a[3])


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
    last_attitude_s: float = -math.inf
    height_m: float | None = None
    position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rates: BodyRates | None = None  # the latest ATTITUDE's
    # ATTITUDE rates by autopilot boot time, for the mean over a frame interval
    rate_history: deque = field(default_factory=lambda: deque(maxlen=RATE_HISTORY))
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    # the latest GLOBAL_POSITION_INT fix and the local position at that moment (a mission's
    # latitude/longitude targets are placed in the local frame from it); None before one
    global_fix: tuple[float, float, tuple[float, float]] | None = None
    statustexts: list[str] = field(default_factory=list)

    def add_rates(self, boot_s: float, rates: BodyRates) -> None:
        """An ATTITUDE message's rates at autopilot time ``boot_s``."""
        self.rates = rates
        if self.rate_history and boot_s < self.rate_history[-1][0]:
            self.rate_history.clear()  # the autopilot rebooted (or reordered): start afresh
        self.rate_history.append((boot_s, rates.roll_rad_s, rates.pitch_rad_s, rates.yaw_rad_s))

    def mean_rates(self, t0_boot_s: float, t1_boot_s: float) -> BodyRates | None:
        """The mean body rates over the autopilot-time interval [t0, t1]: the time integral of
        the ATTITUDE rates (linear between samples, held beyond the first and last) over its
        length. The latest rates when the interval is empty; None before any ATTITUDE."""
        if not self.rate_history:
            return self.rates
        if t1_boot_s <= t0_boot_s:
            return self.rates
        return BodyRates(*mean_over_interval(self.rate_history, t0_boot_s, t1_boot_s))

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


class BootTime:
    """Maps the autopilot's boot time onto the local clock (see the module docstring)."""

    def __init__(self) -> None:
        self.offset_s: float | None = None  # local - boot
        self._last_local_s = 0.0
        self._last_boot_s = -math.inf
        self.reboots = 0

    def observe(self, boot_s: float, local_s: float) -> None:
        if boot_s + 1.0 < self._last_boot_s:
            self.offset_s = None
            self.reboots += 1
        offset = local_s - boot_s
        if self.offset_s is None:
            self.offset_s = offset
        else:
            drift = BOOT_DRIFT_PER_S * max(0.0, local_s - self._last_local_s)
            self.offset_s = min(offset, self.offset_s + drift)
        self._last_local_s, self._last_boot_s = local_s, boot_s

    def to_boot_s(self, local_s: float) -> float | None:
        return None if self.offset_s is None else local_s - self.offset_s


class MavlinkLink:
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
        self._signing_clock = None
        if cfg.signing_key_file:
            key = load_key(cfg.signing_key_file)
            self._signing_clock = SigningClock(cfg.signing_key_file)
            enable_signing(
                self.mav,
                key,
                self._signing_clock.initial(),
                link_id=cfg.source_component,
                require_signed=cfg.require_signed,
            )
        self._acks: dict[int, int] = {}
        self._last_own_heartbeat = -math.inf
        self._rx_seq: int | None = None
        self._send_lock = threading.RLock()
        self._last_stream_request_s = -math.inf
        self._last_persist_s = -math.inf
        self._reboots_handled = 0
        self._link_returned = False

    @classmethod
    def open(
        cls,
        url: str,
        cfg: LinkConfig,
        clock: Clock | None = None,
        tlog_path: Path | None = None,
    ) -> MavlinkLink:
        """A link over the udp / tcp / serial connection that ``url`` names."""
        try:
            transport = open_transport(url, cfg.source_system, cfg.source_component)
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

    def command(self, command: int, *params: float) -> None:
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
                self.poll(block_s=0.05)
                if command in self._acks:
                    return self._acks.pop(command)
        raise LinkError(
            f"no COMMAND_ACK for command {command} after {attempts} tries in {timeout_s:g} s"
        )

    def request_heartbeat(self) -> None:
        """Ask for a HEARTBEAT now (MAV_CMD_REQUEST_MESSAGE, id 0), so an accepted mode change
        or arming is confirmed in one round trip rather than at the next 1 Hz heartbeat.
        ArduPilot maps it to MSG_HEARTBEAT (``GCS_MAVLINK::mavlink_id_to_ap_message_id``,
        libraries/GCS_MAVLink/GCS_Common.cpp). Not waited for: where an autopilot ignores
        it, the 1 Hz heartbeat still confirms."""
        self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HEARTBEAT)

    def _stream_requests(self):
        return (
            (mavlink.MAVLINK_MSG_ID_ATTITUDE, self.cfg.attitude_rate_hz),
            (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, self.cfg.position_rate_hz),
        )

    def request_streams(self, confirm: bool = False) -> dict[int, int | None]:
        """Ask for ATTITUDE and LOCAL_POSITION_NED at our rates (MAV_CMD_SET_MESSAGE_INTERVAL).
        ``confirm``: wait for each COMMAND_ACK, resending as :meth:`command_ack` does; the
        MAV_RESULT per message id (None: no ACK), logged."""
        self._last_stream_request_s = self.clock.now()
        results: dict[int, int | None] = {}
        for msg_id, rate in self._stream_requests():
            if not confirm:
                self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate)
                continue
            try:
                results[msg_id] = self.command_ack(
                    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate, timeout_s=3.0
                )
            except LinkError:
                results[msg_id] = None
            level = logging.INFO if results[msg_id] == 0 else logging.WARNING
            log.log(level, "stream %d at %g Hz: MAV_RESULT %s", msg_id, rate, results[msg_id])
        return results

    def persist_signing(self) -> None:
        """Save the signing timestamp (ahead of use) every PERSIST_EVERY_S; called by the
        mission's upkeep timer."""
        if self._signing_clock is None:
            return
        now = self.clock.now()
        if now - self._last_persist_s >= PERSIST_EVERY_S:
            self._last_persist_s = now
            self._signing_clock.persist(self.mav.signing.timestamp, PERSIST_AHEAD_S)

    def maintain_streams(self) -> str | None:
        """Ask for the streams again when the autopilot rebooted (its boot time went back),
        the link came back after a heartbeat gap, or ATTITUDE stopped while heartbeats
        come (an autopilot sends only HEARTBEAT until asked, after every boot); at most once
        a second. Returns why it asked, or None."""
        now = self.clock.now()
        st = self.state
        if now - st.last_heartbeat_s > self.cfg.heartbeat_timeout_s:
            return None  # nobody to ask
        if now - self._last_stream_request_s < STREAM_RETRY_S:
            return None
        why = None
        if self.boot_time.reboots > self._reboots_handled:
            self._reboots_handled = self.boot_time.reboots
            why = "the autopilot rebooted"
        elif self._link_returned:
            why = "the link came back"
        elif now - st.last_attitude_s > STREAM_STALE_S:
            why = f"no ATTITUDE for {STREAM_STALE_S:g} s"
        if why is None:
            return None
        self._link_returned = False
        log.warning("requesting the telemetry streams again: %s", why)
        self.request_streams()
        return why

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
        boot_ms = int(self.clock.now() * 1000) & 0xFFFFFFFF
        self._send(
            self.mav.set_position_target_local_ned_encode(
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
        """Process everything waiting (waiting up to ``block_s`` for something to arrive)."""
        data = self.transport.read()
        if not data and block_s > 0:
            self.transport.wait(block_s)
            data = self.transport.read()
        if not data:
            return 0
        signing = self.mav.signing
        rejected0 = signing.badsig_count + signing.reject_count
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raises on some malformed input even when robust
            self.counters["decode_error"] += 1
            log.debug("decode error: %s", exc)
            msgs = []
        bad_signatures = signing.badsig_count + signing.reject_count - rejected0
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
            st.kind = {
                mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: Autopilot.ARDUPILOT,
                mavlink.MAV_AUTOPILOT_PX4: Autopilot.PX4,
            }.get(msg.autopilot, Autopilot.OTHER)
            st.custom_mode = msg.custom_mode
            st.mode = _mode_name(st.kind, msg.custom_mode)
            st.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if now - st.last_heartbeat_s > self.cfg.heartbeat_timeout_s:
                self._link_returned = st.last_heartbeat_s > -math.inf
            st.last_heartbeat_s = now
        elif kind == "ATTITUDE":
            p, q, r = msg.rollspeed, msg.pitchspeed, msg.yawspeed
            if math.isfinite(p + q + r):  # NaN or inf in any of them
                boot_s = msg.time_boot_ms / 1000.0
                self.boot_time.observe(boot_s, now)
                st.last_attitude_s = now
                st.add_rates(boot_s, BodyRates(p, q, r))
                st.roll_rad, st.pitch_rad, st.yaw_rad = msg.roll, msg.pitch, msg.yaw
            else:
                self.counters["nan_attitude"] += 1
        elif kind == "LOCAL_POSITION_NED":
            if all(math.isfinite(v) for v in (msg.z, msg.vx, msg.vy, msg.vz)):
                st.height_m = -msg.z
                st.position_ned_m = (msg.x, msg.y, msg.z)
                st.velocity_ned_m_s = (msg.vx, msg.vy, msg.vz)
                st.last_position_s = now
        elif kind == "GLOBAL_POSITION_INT":
            if msg.lat or msg.lon:  # 0/0: no fix yet
                ne = (st.position_ned_m[0], st.position_ned_m[1])
                st.global_fix = (msg.lat * 1e-7, msg.lon * 1e-7, ne)
        elif kind == "COMMAND_ACK":
            self._acks[msg.command] = msg.result
        elif kind == "STATUSTEXT":
            st.statustexts.append(msg.text)
            del st.statustexts[:-20]

    # ------------------------------------------------------------ waits
    def wait_heartbeat(self, timeout_s: float | None = None) -> AutopilotState:
        timeout_s = self.cfg.connect_timeout_s if timeout_s is None else timeout_s
        deadline = self.clock.now() + timeout_s
        asked_s = -math.inf
        while self.clock.now() < deadline:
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

    def figures(self) -> dict:
        """Link figures for logs and reports: packets each way, lost (sequence gaps)."""
        c = self.counters
        received = c["rx"] + c["rx_lost"]
        return {
            "tx_packets": c["tx"],
            "rx_packets": c["rx"],
            "rx_lost": c["rx_lost"],
            "rx_loss_percent": round(100.0 * c["rx_lost"] / received, 3) if received else 0.0,
            "setpoints": c["setpoints"],
            "foreign": c["foreign"],
            "bad_data": c["bad_data"] + c["decode_error"],
            "bad_signature": c["bad_signature"],
            "autopilot_reboots": self.boot_time.reboots,
        }

    def close(self) -> None:
        if self._signing_clock is not None:
            self._signing_clock.persist(self.mav.signing.timestamp)
        self.transport.close()
        if self.tlog is not None:
            self.tlog.close()
