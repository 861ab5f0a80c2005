"""The quadcopter's flight dynamics: JSBSim integrates the 6-DOF rigid body, gravity, drag and
ground contact of ``sitl/jsbsim/aircraft/beesight_quad``; the four rotors are body-frame
external forces at the motor positions and their drag torque an external moment. Motors are
first-order lags on commanded thrust. Fixed step (default 400 Hz); deterministic.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from beesight.vision.frames import rotation_world_from_body

JSBSIM_ROOT = Path(__file__).resolve().parent / "jsbsim"
N_TO_LBF = 0.2248089431
NM_TO_LBFFT = 0.7375621493
FT = 0.3048
HOME_LAT_DEG = -35.363261  # ArduPilot's SITL home (CMAC), so GLOBAL_POSITION_INT looks real
HOME_LON_DEG = 149.165230
EARTH_RADIUS_M = 6378137.0
GRAVITY_M_S2 = 9.80665

# X frame, ArduCopter motor order: (x forward, y right) in metres, spin (+1 CCW, -1 CW)
MOTOR_LAYOUT = (
    (0.12, 0.12, 1.0),  # 1 front right, CCW
    (-0.12, -0.12, 1.0),  # 2 rear left, CCW
    (0.12, -0.12, -1.0),  # 3 front left, CW
    (-0.12, 0.12, -1.0),  # 4 rear right, CW
)


@dataclass(frozen=True)
class QuadParams:
    """Must match the JSBSim model's mass (1 kg) and rotor positions."""

    mass_kg: float = 1.0
    max_thrust_per_motor_n: float = 5.0
    motor_time_constant_s: float = 0.02
    yaw_torque_per_thrust_m: float = 0.016  # rotor drag torque / thrust


DEFAULT_PARAMS = QuadParams()


@dataclass(frozen=True)
class RigidBodyState:
    """Truth state. NED world, FRD body; ``accel_body_m_s2`` is specific force (an IMU's
    reading: about (0, 0, -9.81) at rest)."""

    time_s: float
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rates_body_rad_s: tuple[float, float, float]
    accel_body_m_s2: tuple[float, float, float]
    on_ground: bool
    lat_deg: float
    lon_deg: float

    @property
    def height_m(self) -> float:
        return -self.position_ned_m[2]

    def rotation(self) -> np.ndarray:
        return rotation_world_from_body(self.roll_rad, self.pitch_rad, self.yaw_rad)


def _quiet_jsbsim():
    import jsbsim

    jsbsim.FGJSBBase().debug_lvl = 0
    return jsbsim


def lat_lon_of(north_m: float, east_m: float) -> tuple[float, float]:
    """Latitude and longitude (deg) of a local position from the harness's home (flat
    earth: metres across a test range)."""
    lat = HOME_LAT_DEG + math.degrees(north_m / EARTH_RADIUS_M)
    lon = HOME_LON_DEG + math.degrees(
        east_m / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT_DEG)))
    )
    return lat, lon


def local_of(lat_deg: float, lon_deg: float) -> tuple[float, float]:
    """(north, east) m from the harness's home of a latitude and longitude (the inverse of
    :func:`lat_lon_of`)."""
    north = math.radians(lat_deg - HOME_LAT_DEG) * EARTH_RADIUS_M
    east = (
        math.radians(lon_deg - HOME_LON_DEG) * EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT_DEG))
    )
    return north, east


class QuadDynamics:
    """JSBSim adapter. ``step(thrust_cmd)`` advances one physics step with motor commands in
    [0, 1] (fraction of maximum thrust)."""

    def __init__(
        self,
        params: QuadParams = DEFAULT_PARAMS,
        rate_hz: float = 400.0,
        start_ned_m=(0.0, 0.0, 0.0),
        start_yaw_rad: float = 0.0,
    ) -> None:
        jsbsim = _quiet_jsbsim()
        self.params = params
        self.dt_s = 1.0 / rate_hz
        # JSBSim prints its banner to stdout when the executive is created
        fd = os.dup(1)
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.close(devnull)
            fdm = jsbsim.FGFDMExec(str(JSBSIM_ROOT), None)
            fdm.set_debug_level(0)
            if not fdm.load_model("beesight_quad"):
                raise RuntimeError("JSBSim could not load sitl/jsbsim/aircraft/beesight_quad")
        finally:
            os.dup2(fd, 1)
            os.close(fd)
        self.fdm = fdm
        fdm.set_dt(self.dt_s)
        self._origin_ned = (float(start_ned_m[0]), float(start_ned_m[1]))
        lat0 = HOME_LAT_DEG + math.degrees(start_ned_m[0] / EARTH_RADIUS_M)
        lon0 = HOME_LON_DEG + math.degrees(
            start_ned_m[1] / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT_DEG)))
        )
        fdm["ic/lat-geod-deg"] = lat0
        fdm["ic/long-gc-deg"] = lon0
        fdm["ic/h-agl-ft"] = max(0.08, -float(start_ned_m[2])) / FT
        fdm["ic/psi-true-deg"] = math.degrees(start_yaw_rad)
        for k in ("u", "v", "w"):
            fdm[f"ic/{k}-fps"] = 0.0
        fdm.run_ic()
        self._lat0 = math.radians(HOME_LAT_DEG)
        self._lon0 = math.radians(HOME_LON_DEG)
        self._cos_lat0 = math.cos(self._lat0)
        self._thrust_n = [0.0, 0.0, 0.0, 0.0]
        # property nodes, not path strings: the per-step hot path (about 3 us a step less)
        pm = fdm.get_property_manager()
        self._rotor_nodes = [
            pm.get_node(f"external_reactions/rotor{i + 1}/magnitude", False) for i in range(4)
        ]
        self._torque_node = pm.get_node("external_reactions/rotor_torque/magnitude-lbsft", False)
        self._state_nodes = [
            pm.get_node(name, False)
            for name in (
                "position/lat-geod-rad",
                "position/long-gc-rad",
                "position/h-agl-ft",
                "velocities/v-north-fps",
                "velocities/v-east-fps",
                "velocities/v-down-fps",
                "attitude/phi-rad",
                "attitude/theta-rad",
                "attitude/psi-rad",
                "velocities/p-rad_sec",
                "velocities/q-rad_sec",
                "velocities/r-rad_sec",
                "accelerations/a-pilot-x-ft_sec2",
                "accelerations/a-pilot-y-ft_sec2",
                "accelerations/a-pilot-z-ft_sec2",
            )
        ]
        self._state_getters = [n.get_double_value for n in self._state_nodes]
        self._wind_nodes = [
            pm.get_node(f"atmosphere/wind-{axis}-fps", False) for axis in ("north", "east", "down")
        ]
        nodes = (*self._rotor_nodes, self._torque_node, *self._state_nodes, *self._wind_nodes)
        if any(n is None for n in nodes):
            raise RuntimeError("the beesight_quad JSBSim model lacks an expected property")
        self._motor_alpha = self.dt_s / (params.motor_time_constant_s + self.dt_s)
        self._yaw_per_thrust = [m[2] * params.yaw_torque_per_thrust_m for m in MOTOR_LAYOUT]
        self._time_s = 0.0
        self.wind_ned_m_s = (0.0, 0.0, 0.0)
        self._settle()

    def _settle(self) -> None:
        """Let the legs take the weight before time starts."""
        for _ in range(int(0.5 / self.dt_s)):
            self.fdm.run()
        self._time_s = 0.0

    @property
    def time_s(self) -> float:
        return self._time_s

    def set_rate(self, rate_hz: float) -> None:
        """A new physics step from here on, the state kept (ArduPilot's JSON frame_rate
        changes with SIM_RATE_HZ while the vehicle flies)."""
        self.dt_s = 1.0 / rate_hz
        self.fdm.set_dt(self.dt_s)
        self._motor_alpha = self.dt_s / (self.params.motor_time_constant_s + self.dt_s)

    def set_wind(self, wind_ned_m_s: tuple[float, float, float]) -> None:
        """Wind (where the air moves to), NED m/s."""
        self.wind_ned_m_s = wind_ned_m_s
        for node, v in zip(self._wind_nodes, wind_ned_m_s, strict=True):
            node.set_double_value(v / FT)

    def step(self, thrust_cmd: tuple[float, float, float, float]) -> None:
        alpha = self._motor_alpha
        tmax = self.params.max_thrust_per_motor_n
        thrust = self._thrust_n
        torque = 0.0
        for i in range(4):
            c = thrust_cmd[i]
            c = 0.0 if c < 0.0 else 1.0 if c > 1.0 else c
            t = thrust[i] + alpha * (c * tmax - thrust[i])
            thrust[i] = t
            self._rotor_nodes[i].set_double_value(t * N_TO_LBF)
            torque += self._yaw_per_thrust[i] * t
        self._torque_node.set_double_value(torque * NM_TO_LBFFT)
        self.fdm.run()
        self._time_s += self.dt_s

    @property
    def thrust_n(self) -> tuple[float, ...]:
        return tuple(self._thrust_n)

    def state(self) -> RigidBodyState:
        lat, lon, h_ft, vn, ve, vd, phi, theta, psi, p, q, r, ax, ay, az = [
            get() for get in self._state_getters
        ]
        h = h_ft * FT
        return RigidBodyState(
            time_s=self._time_s,
            position_ned_m=(
                (lat - self._lat0) * EARTH_RADIUS_M,
                (lon - self._lon0) * EARTH_RADIUS_M * self._cos_lat0,
                -h,
            ),
            velocity_ned_m_s=(vn * FT, ve * FT, vd * FT),
            roll_rad=phi,
            pitch_rad=theta,
            yaw_rad=math.atan2(math.sin(psi), math.cos(psi)),
            rates_body_rad_s=(p, q, r),
            accel_body_m_s2=(ax * FT, ay * FT, az * FT),
            on_ground=h < 0.1,
            lat_deg=math.degrees(lat),
            lon_deg=math.degrees(lon),
        )
