"""ArduPilot's JSON physics interface: the harness as the physics of a real ArduCopter SITL.

ArduPilot SITL (``--model JSON``) sends a binary servo packet per physics frame by UDP to
port 9002 and waits for the answer (libraries/SITL/examples/JSON/readme.md):

    uint16 magic = 18458, uint16 frame_rate, uint32 frame_count, uint16 pwm[16]
    (little-endian; a 32-channel variant uses magic 29569)

The physics side answers each with one line of compact JSON, framed as a newline, the
object, a newline: timestamp (s), imu.gyro (body rad/s), imu.accel_body (specific force,
about [0, 0, -9.81] at rest), position (NED m from the home given with ``--home``), velocity
(NED m/s), attitude (roll, pitch, yaw rad). Motors 1-4 are ArduCopter's X frame order, which
is the harness's. PWM 1000-2000 maps linearly to 0-100% thrust.

The lockstep, as ``libraries/SITL/SIM_JSON.cpp`` runs it: ``recv_fdm`` blocks for the answer
(polling every ``UDP_TIMEOUT_MS`` = 100 ms, resending the same servo packet after about a
second without one), and ArduPilot's clock advances by the answers' timestamp differences
(``time_now_us += deltat``): no answer, no time; a repeated frame (the same frame_count) is
answered again without stepping, so its time does not move. ``frame_count`` restarts from 0
when SITL restarts: the physics resets the vehicle (``SIM_JSON.cpp`` likewise takes a
timestamp going back as a physics reset). ``frame_rate`` is SIM_RATE_HZ and may change in
flight: the physics takes the new step and keeps the state.
"""

from __future__ import annotations

import json
import logging
import socket
import struct
from collections.abc import Callable
from dataclasses import dataclass

from beesight.config.errors import BeesightError
from beesight.sitl.vehicle.dynamics import QuadDynamics, RigidBodyState

log = logging.getLogger("beesight.sitl.json")

MAGIC_16 = 18458
MAGIC_32 = 29569
_HEADER = struct.Struct("<HHI")
DEFAULT_PORT = 9002


class ServoPacketError(BeesightError):
    """Not a servo packet of ArduPilot's JSON interface."""


@dataclass(frozen=True)
class ServoPacket:
    frame_rate_hz: int
    frame_count: int
    pwm_us: tuple[int, ...]

    def motor_commands(self) -> tuple[float, float, float, float]:
        """Motors 1-4 as fractions of full thrust (PWM 1000 -> 0, 2000 -> 1)."""
        return tuple(min(1.0, max(0.0, (p - 1000) / 1000.0)) for p in self.pwm_us[:4])


def decode_servo_packet(data: bytes) -> ServoPacket:
    if len(data) < _HEADER.size:
        raise ServoPacketError(f"servo packet too short ({len(data)} bytes)")
    magic, rate, count = _HEADER.unpack_from(data)
    channels = {MAGIC_16: 16, MAGIC_32: 32}.get(magic)
    if channels is None:
        raise ServoPacketError(f"bad magic {magic} (want {MAGIC_16} or {MAGIC_32})")
    expected = _HEADER.size + 2 * channels
    if len(data) != expected:
        raise ServoPacketError(f"servo packet of {len(data)} bytes; magic {magic} needs {expected}")
    if rate <= 0:
        raise ServoPacketError("frame_rate must be positive")
    pwm = struct.unpack_from(f"<{channels}H", data, _HEADER.size)
    return ServoPacket(rate, count, pwm)


def encode_servo_packet(frame_rate_hz: int, frame_count: int, pwm_us) -> bytes:
    """What ArduPilot sends (used by tests playing ArduPilot's part)."""
    pwm = list(pwm_us) + [0] * (16 - len(pwm_us))
    return _HEADER.pack(MAGIC_16, frame_rate_hz, frame_count) + struct.pack("<16H", *pwm[:16])


def encode_state(state: RigidBodyState, timestamp_s: float) -> bytes:
    """One reply: newline, compact JSON object, newline."""
    body = {
        "timestamp": round(timestamp_s, 9),
        "imu": {
            "gyro": [round(v, 6) for v in state.rates_body_rad_s],
            "accel_body": [round(v, 5) for v in state.accel_body_m_s2],
        },
        "position": [round(v, 5) for v in state.position_ned_m],
        "velocity": [round(v, 5) for v in state.velocity_ned_m_s],
        "attitude": [round(state.roll_rad, 6), round(state.pitch_rad, 6), round(state.yaw_rad, 6)],
    }
    return b"\n" + json.dumps(body, separators=(",", ":")).encode() + b"\n"


class JsonPhysicsServer:
    """Answers ArduPilot SITL's servo packets with the JSBSim vehicle's state.

    A repeated frame_count is answered again without stepping; a frame_count that goes
    backwards means SITL restarted, and the vehicle is reset (``on_restart()`` is called); a
    new frame_rate changes the physics step with the state kept. ``on_state(state)`` is
    called after each physics step (e.g. to check collisions and render the camera at its own
    rate). Counters: ``frames`` answered, ``repeats``, ``restarts``, ``rate_changes``,
    ``rejected`` (not servo packets).
    """

    def __init__(
        self,
        make_dynamics: Callable[[int], QuadDynamics],
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        on_state: Callable[[RigidBodyState], None] | None = None,
        on_restart: Callable[[], None] | None = None,
    ) -> None:
        self.make_dynamics = make_dynamics
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.settimeout(0.5)
        self.on_state = on_state
        self.on_restart = on_restart
        self.repeats = self.restarts = self.rate_changes = 0
        self.peer: tuple[str, int] | None = None  # where the firmware sends from
        self.dynamics: QuadDynamics | None = None
        self._last_count: int | None = None
        self._reply = b""
        self.frames = 0
        self.rejected = 0

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def handle(self, data: bytes) -> bytes | None:
        """The reply to one datagram (None for garbage)."""
        try:
            packet = decode_servo_packet(data)
        except ServoPacketError as exc:
            self.rejected += 1
            log.debug("ignored datagram: %s", exc)
            return None
        dyn = self.dynamics
        restarted = self._last_count is not None and packet.frame_count < self._last_count
        if dyn is None or restarted:
            if restarted:
                self.restarts += 1
                log.warning(
                    "SITL restarted (frame %d after %d): vehicle reset",
                    packet.frame_count,
                    self._last_count,
                )
                if self.on_restart is not None:
                    self.on_restart()
            dyn = self.dynamics = self.make_dynamics(packet.frame_rate_hz)
            self._last_count = None
        elif abs(dyn.dt_s * packet.frame_rate_hz - 1.0) > 1e-9:
            self.rate_changes += 1
            log.info("frame rate now %d Hz", packet.frame_rate_hz)
            dyn.set_rate(packet.frame_rate_hz)
        if self._last_count is not None and packet.frame_count == self._last_count:
            self.repeats += 1
            return self._reply
        steps = 1 if self._last_count is None else packet.frame_count - self._last_count
        commands = packet.motor_commands()
        for _ in range(min(steps, packet.frame_rate_hz)):  # bounded catch-up after a gap
            dyn.step(commands)
        self._last_count = packet.frame_count
        state = dyn.state()
        if self.on_state is not None:
            self.on_state(state)
        self._reply = encode_state(state, dyn.time_s)
        self.frames += 1
        return self._reply

    def serve(self, should_stop: Callable[[], bool] = lambda: False) -> None:
        while not should_stop():
            try:
                data, addr = self.sock.recvfrom(1024)
            except TimeoutError:
                continue
            reply = self.handle(data)
            if reply is not None:
                self.peer = addr
                self.sock.sendto(reply, addr)

    def counters(self) -> dict[str, int]:
        return {
            "json_frames": self.frames,
            "json_repeats": self.repeats,
            "json_restarts": self.restarts,
            "json_rate_changes": self.rate_changes,
            "json_rejected": self.rejected,
        }

    def close(self) -> None:
        self.sock.close()


def hover_pwm(dynamics: QuadDynamics) -> int:
    """The PWM at which the four motors together carry the vehicle's weight."""
    p = dynamics.params
    frac = p.mass_kg * 9.80665 / (4 * p.max_thrust_per_motor_n)
    return int(round(1000 + 1000 * frac))


__all__ = [
    "DEFAULT_PORT",
    "JsonPhysicsServer",
    "ServoPacket",
    "ServoPacketError",
    "decode_servo_packet",
    "encode_servo_packet",
    "encode_state",
    "hover_pwm",
]
