"""PX4's side of its simulator interface, as ``SimulatorMavlink.cpp`` plays it: connect to
the simulator's TCP port (retrying while it does not listen yet), a HEARTBEAT to start the
sensors, ask for HIL_STATE_QUATERNION (MAV_CMD_SET_MESSAGE_INTERVAL, 5000 us), then for every
HIL_SENSOR one HIL_ACTUATOR_CONTROLS (motors 0..1, armed flag, lockstep flag): the
simulator steps only on it. For the stand-in PX4 of the tests, which flies the harness's own
PX4 personality with its physics across this wire. Quacks like
:class:`~beesight.sitl.vehicle.dynamics.QuadDynamics`, so :class:`SimVehicle` flies it."""

from __future__ import annotations

import math
import socket
import time

from beesight.companion.mavlink.dialect import mavlink
from beesight.config.errors import BeesightError
from beesight.sitl.firmware.px4_hil import ARMED, HOME_ALT_M, STATE_MSG_ID
from beesight.sitl.vehicle.dynamics import RigidBodyState, local_of


class HilLinkError(BeesightError):
    """The simulator closed the connection or never answered."""


class HilPhysicsClient:
    """See the module docstring. ``armed()`` says whether to flag the controls armed."""

    def __init__(self, host: str, port: int, connect_timeout_s: float = 60.0, armed=None) -> None:
        deadline = time.monotonic() + connect_timeout_s
        while True:
            try:
                self.sock = socket.create_connection((host, port), timeout=1.0)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise HilLinkError(f"no simulator on tcp {host}:{port}") from None
                time.sleep(0.5)  # "Waiting for simulator to accept connection on TCP port"
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.settimeout(5.0)
        self.mav = mavlink.MAVLink(None, 1, 1)
        self.mav.robust_parsing = True
        self.armed = armed or (lambda: False)
        self.dt_s = 0.004
        self._time_s = 0.0
        self._quat: object | None = None
        self._imu: object | None = None
        self._pending: list = []
        self._send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, 12, 0, 0, 0))
        self._send(
            self.mav.command_long_encode(
                0, 0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, STATE_MSG_ID, 5e3, 0, 0, 0, 0, 0
            )
        )
        self._next_sensor()

    @property
    def time_s(self) -> float:
        return self._time_s

    def set_wind(self, wind_ned_m_s) -> None:
        """The wind is the simulator's."""

    def _send(self, msg) -> None:
        self.sock.sendall(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256

    def _next_sensor(self) -> None:
        """Read up to the next HIL_SENSOR (keeping the latest truth on the way)."""
        while True:
            while self._pending:
                msg = self._pending.pop(0)
                kind = msg.get_type()
                if kind == "HIL_STATE_QUATERNION":
                    self._quat = msg
                elif kind == "HIL_SENSOR" and msg.id == 0:
                    self._imu = msg
                    self._time_s = msg.time_usec * 1e-6
                    if self._quat is not None:
                        return
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                raise HilLinkError("the simulator sent no HIL_SENSOR for 5 s") from None
            if not data:
                raise HilLinkError("the simulator closed the connection")
            self._pending.extend(self.mav.parse_buffer(data) or [])

    def step(self, thrust_cmd) -> None:
        controls = [min(1.0, max(0.0, float(c))) for c in thrust_cmd] + [0.0] * 12
        armed = self.armed()
        self._send(
            self.mav.hil_actuator_controls_encode(
                int(self._time_s * 1e6), controls[:16], ARMED if armed else 0, 1
            )
        )
        self._next_sensor()

    def state(self) -> RigidBodyState:
        q, imu = self._quat, self._imu
        w, x, y, z = q.attitude_quaternion
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        lat, lon = q.lat * 1e-7, q.lon * 1e-7
        n, e = local_of(lat, lon)
        height = q.alt * 1e-3 - HOME_ALT_M
        return RigidBodyState(
            time_s=self._time_s,
            position_ned_m=(n, e, -height),
            velocity_ned_m_s=(q.vx * 0.01, q.vy * 0.01, q.vz * 0.01),
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=yaw,
            rates_body_rad_s=(imu.xgyro, imu.ygyro, imu.zgyro),
            accel_body_m_s2=(imu.xacc, imu.yacc, imu.zacc),
            on_ground=height < 0.1,
            lat_deg=lat,
            lon_deg=lon,
        )

    def close(self) -> None:
        self.sock.close()
