"""ArduPilot's side of its JSON physics interface, as ``libraries/SITL/SIM_JSON.cpp`` plays
it (``output_servos`` then ``recv_fdm``): one servo packet per physics step to the physics'
UDP port, then block for the answer, polling every 100 ms (``UDP_TIMEOUT_MS``) and resending
the same packet after a second without one; the step's time is the difference of the
answers' timestamps. For the stand-in firmware of the tests, which flies the harness's own
ArduCopter personality with its physics on the far side of this wire, exactly where a real
ArduCopter SITL has it. Quacks like :class:`~beesight.sitl.vehicle.dynamics.QuadDynamics`
(``step``, ``state``, ``time_s``, ``dt_s``), so :class:`SimVehicle` flies it unchanged."""

from __future__ import annotations

import json
import socket

from beesight.config.errors import BeesightError
from beesight.sitl.firmware.ardupilot_json import encode_servo_packet
from beesight.sitl.vehicle.dynamics import RigidBodyState, lat_lon_of

UDP_TIMEOUT_S = 0.1  # SIM_JSON.cpp UDP_TIMEOUT_MS
RESEND_AFTER_S = 1.0  # "No JSON sensor message received, resending servos"


class JsonAnswerError(BeesightError):
    """The physics' answer is not the JSON SIM_JSON.cpp parses."""


def decode_answer(data: bytes) -> dict:
    """The last complete JSON object of a datagram framed as SIM_JSON.cpp splits it (on
    newlines), with its mandatory fields (timestamp, imu.gyro, imu.accel_body, position,
    velocity, and attitude or quaternion)."""
    lines = [line for line in data.split(b"\n") if line.strip()]
    if not lines:
        raise JsonAnswerError("empty answer")
    try:
        obj = json.loads(lines[-1])
    except ValueError as exc:
        raise JsonAnswerError(f"not JSON: {exc}") from None
    imu = obj.get("imu", {})
    if not all(k in obj for k in ("timestamp", "position", "velocity")) or not all(
        k in imu for k in ("gyro", "accel_body")
    ):
        raise JsonAnswerError(f"a mandatory field is missing: {sorted(obj)}")
    if "attitude" not in obj and "quaternion" not in obj:
        raise JsonAnswerError("neither attitude nor quaternion")
    return obj


class JsonPhysicsClient:
    """See the module docstring. ``pwm_of(command)``: motor command (0-1) -> PWM us."""

    def __init__(self, host: str, port: int, rate_hz: int = 1200) -> None:
        self.addr = (host, port)
        self.rate_hz = rate_hz
        self.dt_s = 1.0 / rate_hz
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(UDP_TIMEOUT_S)
        self.frame_count = 0
        self.resends = 0
        self._answer: dict | None = None
        self._time_s = 0.0
        self._t0: float | None = None  # the physics' first timestamp

    @property
    def time_s(self) -> float:
        return self._time_s

    def set_wind(self, wind_ned_m_s) -> None:
        """The wind is the physics' (nothing to send)."""

    def step(self, thrust_cmd) -> None:
        pwm = [int(round(1000 + 1000 * min(1.0, max(0.0, c)))) for c in thrust_cmd]
        packet = encode_servo_packet(self.rate_hz, self.frame_count, pwm)
        self.sock.sendto(packet, self.addr)
        waited = 0.0
        while True:
            try:
                data, _ = self.sock.recvfrom(65536)
                break
            except TimeoutError:
                waited += UDP_TIMEOUT_S
                if waited >= RESEND_AFTER_S:
                    waited = 0.0
                    self.resends += 1
                    self.sock.sendto(packet, self.addr)
        self._answer = decode_answer(data)
        t = float(self._answer["timestamp"])
        if self._t0 is None or t < self._t0 + self._time_s - 1e-9:
            self._t0 = t - self._time_s  # first answer, or the physics reset: time goes on
        self._time_s = t - self._t0
        self.frame_count += 1

    def state(self) -> RigidBodyState:
        if self._answer is None:
            self.step((0.0, 0.0, 0.0, 0.0))  # the physics' state before anything spins
        a = self._answer
        n, e, d = (float(v) for v in a["position"])
        roll, pitch, yaw = (float(v) for v in a["attitude"])
        lat, lon = lat_lon_of(n, e)
        return RigidBodyState(
            time_s=self._time_s,
            position_ned_m=(n, e, d),
            velocity_ned_m_s=tuple(float(v) for v in a["velocity"]),
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=yaw,
            rates_body_rad_s=tuple(float(v) for v in a["imu"]["gyro"]),
            accel_body_m_s2=tuple(float(v) for v in a["imu"]["accel_body"]),
            on_ground=-d < 0.1,
            lat_deg=lat,
            lon_deg=lon,
        )

    def close(self) -> None:
        self.sock.close()
