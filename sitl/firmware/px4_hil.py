"""PX4's simulator interface: the harness as the simulator of a real PX4 SITL, over the
MAVLink HIL messages of PX4's ``simulator_mavlink`` module (the one jMAVSim and Gazebo
classic use; ``src/modules/simulation/simulator_mavlink/SimulatorMavlink.cpp``, v1.15).

- Transport: PX4 is the TCP client. ``px4-rc.simulator`` runs ``simulator_mavlink start -c
  $((4560+px4_instance))``, and PX4 logs "Waiting for simulator to accept connection on TCP
  port 4560" until the simulator listens there.
- PX4 -> simulator: HEARTBEAT first ("to initiate the SITL simulator to start sending sensor
  data"), a COMMAND_LONG asking for HIL_STATE_QUATERNION (ground truth), then one
  HIL_ACTUATOR_CONTROLS per actuator update: ``controls[i]`` = ``actuator_outputs_sim``
  (motors 0..1, zero while disarmed), ``mode`` with MAV_MODE_FLAG_SAFETY_ARMED when armed,
  ``flags`` bit 0 set when PX4 runs lockstep.
- Simulator -> PX4: HIL_SENSOR (``time_usec`` sets PX4's clock: ``px4_clock_settime`` on
  the sensor with ``id`` 0, which drives the lockstep; accel m/s2 specific force, gyro rad/s,
  mag gauss, abs_pressure hPa, pressure_alt m, temperature C; ``fields_updated`` the
  SensorSource bits ACCEL 0b111, GYRO 0b111000, MAG 0b111000000, BARO 0b1101000000000),
  HIL_GPS (lat/lon 1e-7 deg, alt mm, eph/epv cm, vel/vn/ve/vd cm/s, cog cdeg, fix 3), and
  HIL_STATE_QUATERNION (the truth, for PX4's groundtruth topics).
- Lockstep, as the simulators do it: the harness steps its physics by one sensor period only
  once PX4 has answered the last HIL_SENSOR with HIL_ACTUATOR_CONTROLS (PX4 waits for its
  modules, ``px4_lockstep_wait_for_components``, then sends); before PX4's first actuator
  message (it is booting) sensors go out without waiting. Either way the simulator keeps
  real time (x ``speedup``, PX4_SIM_SPEED_FACTOR), as Gazebo and jMAVSim do, and PX4 follows
  its clock. A closed connection is a PX4 restart: the next one starts a fresh vehicle.

Rates (jMAVSim's ``-r 250`` and Gazebo classic's iris): HIL_SENSOR 250 Hz (mag and baro in
every fifth, 50 Hz), HIL_GPS 10 Hz, HIL_STATE_QUATERNION with every HIL_SENSOR once PX4 has
asked for it (``request_hil_state_quaternion``: MAV_CMD_SET_MESSAGE_INTERVAL, 5000 us).
Noise (seeded, white, per axis): accel 0.05 m/s2, gyro 0.003
rad/s, mag 0.002 gauss, baro 0.01 hPa; GPS 0.3 m horizontal / 0.5 m vertical accuracy
reported with its true position. The magnetic field is the World Magnetic Model's at the
harness's home (CMAC, -35.36 149.17: 57.5 uT, inclination -65.9, declination +12.4 deg),
which is what PX4's EKF expects from its own WMM tables there."""

from __future__ import annotations

import logging
import math
import socket
import time
from collections.abc import Callable

import numpy as np

from beesight.companion.mavlink.dialect import mavlink
from beesight.sitl.vehicle.dynamics import QuadDynamics, RigidBodyState, lat_lon_of
from beesight.vision.frames import rotation_world_from_body

log = logging.getLogger("beesight.sitl.px4")

DEFAULT_PORT = 4560
SENSOR_HZ = 250
GPS_HZ = 10
HOME_ALT_M = 584.0
ACCEL_NOISE_M_S2, GYRO_NOISE_RAD_S, MAG_NOISE_GAUSS, BARO_NOISE_HPA = 0.05, 0.003, 0.002, 0.01
_F, _INC, _DEC = 0.575, math.radians(-65.9), math.radians(12.4)
MAG_NED_GAUSS = np.array(
    [
        _F * math.cos(_INC) * math.cos(_DEC),
        _F * math.cos(_INC) * math.sin(_DEC),
        _F * math.sin(_INC),
    ]
)
FIELDS_IMU_MAG_BARO = 0b111 | 0b111000 | 0b111000000 | 0b1101000000000
FIELDS_IMU = 0b111 | 0b111000
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
STATE_MSG_ID = mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION


def pressure_hpa(altitude_m: float) -> float:
    """The ISA pressure at ``altitude_m`` above mean sea level."""
    return 1013.25 * (1.0 - 2.25577e-5 * altitude_m) ** 5.25588


def hil_sensor(mav, s: RigidBodyState, t_us: int, rng, with_mag_baro: bool = True):
    """HIL_SENSOR of the state ``s`` (IMU every time, mag and baro when ``with_mag_baro``)."""
    acc = np.asarray(s.accel_body_m_s2) + rng.normal(0.0, ACCEL_NOISE_M_S2, 3)
    gyr = np.asarray(s.rates_body_rad_s) + rng.normal(0.0, GYRO_NOISE_RAD_S, 3)
    r = rotation_world_from_body(s.roll_rad, s.pitch_rad, s.yaw_rad)
    mag = r.T @ MAG_NED_GAUSS + rng.normal(0.0, MAG_NOISE_GAUSS, 3)
    alt = HOME_ALT_M + s.height_m
    baro = pressure_hpa(alt) + rng.normal(0.0, BARO_NOISE_HPA)
    return mav.hil_sensor_encode(
        t_us,
        *(float(v) for v in acc),
        *(float(v) for v in gyr),
        *(float(v) for v in mag),
        float(baro),
        0.0,
        float(alt),
        15.0 - 0.0065 * alt,
        FIELDS_IMU_MAG_BARO if with_mag_baro else FIELDS_IMU,
        0,
    )


def hil_gps(mav, s: RigidBodyState, t_us: int):
    lat, lon = lat_lon_of(*s.position_ned_m[:2])
    vn, ve, vd = s.velocity_ned_m_s
    ground = math.hypot(vn, ve)
    cog = (math.degrees(math.atan2(ve, vn)) % 360.0) * 100.0 if ground > 0.2 else 65535
    return mav.hil_gps_encode(
        t_us,
        3,
        int(round(lat * 1e7)),
        int(round(lon * 1e7)),
        int(round((HOME_ALT_M + s.height_m) * 1000)),
        30,
        50,
        int(round(ground * 100)),
        int(round(vn * 100)),
        int(round(ve * 100)),
        int(round(vd * 100)),
        int(cog),
        12,
    )


def hil_state_quaternion(mav, s: RigidBodyState, t_us: int):
    cr, sr = math.cos(s.roll_rad / 2), math.sin(s.roll_rad / 2)
    cp, sp = math.cos(s.pitch_rad / 2), math.sin(s.pitch_rad / 2)
    cy, sy = math.cos(s.yaw_rad / 2), math.sin(s.yaw_rad / 2)
    q = [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
    lat, lon = lat_lon_of(*s.position_ned_m[:2])
    vn, ve, vd = s.velocity_ned_m_s
    acc_mg = [int(round(a / 9.80665 * 1000)) for a in s.accel_body_m_s2]
    return mav.hil_state_quaternion_encode(
        t_us,
        q,
        *s.rates_body_rad_s,
        int(round(lat * 1e7)),
        int(round(lon * 1e7)),
        int(round((HOME_ALT_M + s.height_m) * 1000)),
        int(round(vn * 100)),
        int(round(ve * 100)),
        int(round(vd * 100)),
        0,
        0,
        *acc_mg,
    )


class Px4HilServer:
    """The simulator side (see the module docstring). ``make_dynamics()`` a fresh vehicle at
    the start (each PX4 connection); ``on_state(state)`` after each physics step,
    ``on_restart()`` when a PX4 connects again."""

    def __init__(
        self,
        make_dynamics: Callable[[], QuadDynamics],
        port: int = DEFAULT_PORT,
        on_state: Callable[[RigidBodyState], None] | None = None,
        on_restart: Callable[[], None] | None = None,
        seed: int = 0,
        speedup: float = 1.0,
    ) -> None:
        self.make_dynamics = make_dynamics
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind(("127.0.0.1", port))
        self.listener.listen(1)
        self.listener.settimeout(0.5)
        self.on_state, self.on_restart = on_state, on_restart
        self.rng = np.random.default_rng([seed, 4560])
        self.speedup = speedup
        self.mav = mavlink.MAVLink(None, 1, 51)  # the simulator's ids (PX4 ignores them)
        self.mav.robust_parsing = True
        self.dynamics: QuadDynamics | None = None
        self.conn: socket.socket | None = None
        self.connections = self.sensor_messages = self.actuator_messages = 0
        self.lockstep_waits = self.restarts = 0
        self.armed = False
        self.state_requested = False
        self._motors = (0.0, 0.0, 0.0, 0.0)
        self._first_actuator = False
        self._awaiting = False  # a HIL_SENSOR went out; its HIL_ACTUATOR_CONTROLS not yet in

    @property
    def port(self) -> int:
        return self.listener.getsockname()[1]

    def _accept(self) -> bool:
        try:
            conn, _ = self.listener.accept()
        except TimeoutError:
            return False
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(0.5)
        self.connections += 1
        if self.connections > 1:
            self.restarts += 1
            if self.on_restart is not None:
                self.on_restart()
        self.conn = conn
        self.dynamics = self.make_dynamics()
        self._first_actuator = self._awaiting = self.state_requested = False
        self._motors = (0.0, 0.0, 0.0, 0.0)
        self._wall0 = time.monotonic()
        log.info("PX4 connected (connection %d)", self.connections)
        return True

    def _read(self, wait: bool) -> bool:
        """Read what PX4 sent (waiting up to 0.5 s when ``wait``); False when it closed."""
        self.conn.settimeout(0.5 if wait else 0.0)
        try:
            data = self.conn.recv(65536)
        except (TimeoutError, BlockingIOError):
            return True
        except OSError:
            data = b""
        if not data:
            return False
        for msg in self.mav.parse_buffer(data) or []:
            kind = msg.get_type()
            if kind == "COMMAND_LONG" and int(msg.param1) == STATE_MSG_ID:
                self.state_requested = msg.param2 > 0
            elif kind == "HIL_ACTUATOR_CONTROLS":
                self.actuator_messages += 1
                self.armed = bool(msg.mode & ARMED)
                self._motors = tuple(min(1.0, max(0.0, c)) for c in msg.controls[:4])
                self._first_actuator, self._awaiting = True, False
        return True

    def _send(self, msg) -> None:
        self.conn.sendall(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256

    def _drop(self) -> None:
        log.warning("PX4 closed the simulator connection")
        self.conn.close()
        self.conn = None

    def serve(self, should_stop: Callable[[], bool] = lambda: False) -> None:
        period = 1.0 / SENSOR_HZ
        while not should_stop():
            if self.conn is None:
                self._accept()
                continue
            dyn = self.dynamics
            if self._awaiting and self._first_actuator:  # lockstep: no answer, no time
                self.lockstep_waits += 1
                if not self._read(wait=True):
                    self._drop()
                continue
            if not self._read(wait=False):
                self._drop()
                continue
            steps = max(1, round(period / dyn.dt_s))
            for _ in range(steps):
                dyn.step(self._motors)
            s = dyn.state()
            if self.on_state is not None:
                self.on_state(s)
            try:
                t_us = int(round(dyn.time_s * 1e6)) + 1
                k = self.sensor_messages
                # counted (and awaited) before the bytes leave: PX4 may answer before we return
                self.sensor_messages += 1
                self._awaiting = True
                self._send(hil_sensor(self.mav, s, t_us, self.rng, with_mag_baro=k % 5 == 0))
                if k % (SENSOR_HZ // GPS_HZ) == 0:
                    self._send(hil_gps(self.mav, s, t_us))
                if self.state_requested:
                    self._send(hil_state_quaternion(self.mav, s, t_us))
            except OSError:  # PX4 went away mid-send: its next connection is a restart
                self._drop()
                continue
            # the simulator keeps real time (x speedup), as Gazebo and jMAVSim do; PX4 follows
            ahead = dyn.time_s / self.speedup - (time.monotonic() - self._wall0)
            if ahead > 0:
                time.sleep(ahead)

    def counters(self) -> dict[str, int]:
        return {
            "hil_connections": self.connections,
            "hil_restarts": self.restarts,
            "hil_sensor": self.sensor_messages,
            "hil_actuator_controls": self.actuator_messages,
            "hil_lockstep_waits": self.lockstep_waits,
        }

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
        self.listener.close()
