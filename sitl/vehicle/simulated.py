"""The simulated vehicle: JSBSim dynamics, the flight controller and seeded wind, stepped at
fixed rates (physics divisible by control, checked at start)."""

from __future__ import annotations

import math

import numpy as np

from beesight.config.errors import ConfigError
from beesight.sitl.vehicle.dynamics import DEFAULT_PARAMS, QuadDynamics, QuadParams, RigidBodyState
from beesight.sitl.vehicle.flight_controller import FlightController, FlightTarget

IDLE = FlightTarget("idle")


class Wind:
    """Mean wind plus gusts: first-order filtered Gaussian noise per axis, seeded. The
    normal deviates are drawn from ``rng`` in blocks: the same sequence as one draw per
    update (numpy's Generator fills a block in order), without a call per update."""

    BLOCK = 1024  # updates per draw

    def __init__(
        self,
        mean_ned_m_s=(0.0, 0.0, 0.0),
        gust_std_m_s: float = 0.0,
        time_constant_s: float = 2.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.mean = tuple(float(v) for v in mean_ned_m_s)
        self.std = gust_std_m_s
        self.tau = time_constant_s
        self.rng = rng or np.random.default_rng(0)
        self._gust = (0.0, 0.0, 0.0)
        self._noise: list[float] = []
        self._next = 0
        self._dt_s = math.nan
        self._a = self._b = 0.0

    def update(self, dt_s: float) -> tuple[float, float, float]:
        if self.std > 0.0:
            if dt_s != self._dt_s:
                self._dt_s = dt_s
                self._a = math.exp(-dt_s / self.tau)
                self._b = self.std * math.sqrt(1.0 - self._a * self._a)
            if self._next >= len(self._noise):
                self._noise = self.rng.standard_normal(3 * self.BLOCK).tolist()
                self._next = 0
            i, a, b, noise = self._next, self._a, self._b, self._noise
            self._next = i + 3
            g = self._gust
            # vertical gusts are weaker
            self._gust = (
                a * g[0] + b * noise[i],
                a * g[1] + b * noise[i + 1],
                0.3 * (a * g[2] + b * noise[i + 2]),
            )
        m, g = self.mean, self._gust
        return (m[0] + g[0], m[1] + g[1], m[2] + g[2])


class SimVehicle:
    """Holds a :class:`FlightTarget` and flies it. ``advance(t)`` steps physics to time t."""

    def __init__(
        self,
        start_ned_m=(0.0, 0.0, 0.0),
        start_yaw_rad: float = 0.0,
        physics_hz: float = 400.0,
        control_hz: float = 200.0,
        params: QuadParams = DEFAULT_PARAMS,
        wind: Wind | None = None,
        dynamics: QuadDynamics | None = None,
    ) -> None:
        """``dynamics``: the physics to fly (default JSBSim at ``physics_hz``); e.g. a
        firmware's far side of ArduPilot's JSON interface (stand-in firmware)."""
        ratio = physics_hz / control_hz
        if physics_hz < 400.0 and dynamics is None:  # an interface's physics has its own rate
            raise ConfigError(f"must be >= 400 Hz; got {physics_hz}", key="sitl.physics_hz")
        if abs(ratio - round(ratio)) > 1e-9 or ratio < 1:
            raise ConfigError(
                f"physics rate {physics_hz} Hz must be a multiple of the control "
                f"rate {control_hz} Hz",
                key="sitl.control_hz",
            )
        self.dynamics = dynamics or QuadDynamics(params, physics_hz, start_ned_m, start_yaw_rad)
        self.controller = FlightController(params)
        self.wind = wind or Wind()
        self.target = IDLE
        self._every = int(round(ratio))
        self._step = 0
        self._cmd = (0.0, 0.0, 0.0, 0.0)
        self._state = self.dynamics.state()
        self.dt_s = self.dynamics.dt_s

    @property
    def time_s(self) -> float:
        return self.dynamics.time_s

    @property
    def state(self) -> RigidBodyState:
        """The truth state as of the last control update (or the latest step)."""
        return self._state

    def step(self) -> None:
        dyn = self.dynamics
        if self._step % self._every == 0:
            if self.wind.std > 0.0 or any(self.wind.mean):
                dyn.set_wind(self.wind.update(self.dt_s * self._every))
            self._state = dyn.state()
            self._cmd = self.controller.update(self._state, self.target, self.dt_s * self._every)
        dyn.step(self._cmd)
        self._step += 1

    def advance(self, t_s: float) -> RigidBodyState:
        while self.dynamics.time_s + 0.5 * self.dt_s < t_s:
            self.step()
        self._state = self.dynamics.state()
        return self._state
