"""The SITL world around real autopilot firmware: ArduCopter SITL (``--model JSON``) flies
the harness's JSBSim quadcopter over ArduPilot's JSON physics interface
(:mod:`beesight.sitl.firmware.ardupilot_json`), PX4 SITL over its simulator_mavlink HIL
messages (:mod:`beesight.sitl.firmware.px4_hil`), and the harness does for it what it does for
its own simulated autopilot (:class:`~beesight.sitl.flights.monitor.WorldMonitor`): the
world's collisions, clearance and goal judged from the true state, the trajectory journal,
and the virtual camera rendered at its frame rate from the vehicle the firmware flies,
published as the same MJPEG stream (``beesight fly --camera http://.../stream.mjpg``).

Time is the firmware's: the physics steps only when the firmware answers (a servo packet, an
actuator message: lockstep), so the camera's frames and the checks follow the firmware's
clock, real time or its ``--speedup``. A firmware restart (frame_count back to 0; PX4: a new
connection) resets the vehicle to the start and the harness's clock goes on from where it
was, so the journal's times never go back."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from beesight.sitl.config import SimulationConfig
from beesight.sitl.firmware.ardupilot_json import DEFAULT_PORT, JsonPhysicsServer
from beesight.sitl.firmware.px4_hil import DEFAULT_PORT as PX4_PORT
from beesight.sitl.firmware.px4_hil import Px4HilServer
from beesight.sitl.flights.journal import FlightJournal
from beesight.sitl.flights.monitor import SitlSummary, WorldMonitor
from beesight.sitl.vehicle.dynamics import (
    HOME_LAT_DEG,
    HOME_LON_DEG,
    QuadDynamics,
    RigidBodyState,
)
from beesight.sitl.vehicle.simulated import Wind
from beesight.sitl.world.model import World
from beesight.sitl.world.randomize import randomized

log = logging.getLogger("beesight.sitl.firmware")

WIND_PERIOD_S = 0.02  # the gusts are updated at 50 Hz of physics time
PX4_PHYSICS_HZ = 1000  # four physics steps per HIL_SENSOR at 250 Hz


class FirmwareHarness(WorldMonitor):
    """See the module docstring. ``interface``: ``"ardupilot-json"`` (ArduPilot's JSON
    physics, UDP ``port``, default 9002) or ``"px4"`` (PX4's simulator_mavlink HIL messages,
    TCP ``port``, default 4560: :mod:`beesight.sitl.firmware.px4_hil`). ``serve(duration_s,
    should_stop)`` answers the firmware until ``duration_s`` of its time has passed or
    ``should_stop()``."""

    def __init__(
        self,
        world: World,
        cfg: SimulationConfig,
        out: Path | None = None,
        json_port: int | None = None,
        camera_port: int | None = 8080,
        frame_sink=None,
        interface: str = "ardupilot-json",
    ) -> None:
        cfg, world, conditions = randomized(cfg, world)
        journal = FlightJournal(out) if out is not None else None
        super().__init__(
            world, cfg, conditions, journal=journal, camera_port=camera_port, frame_sink=frame_sink
        )
        n, e, _ = world.start.position_ned_m
        self._start = ((n, e, 0.0), math.radians(world.start.yaw_deg))
        s = cfg.sitl
        self.wind = Wind(
            s.wind.mean_ned_m_s,
            s.wind.gust_std_m_s,
            s.wind.gust_time_constant_s,
            np.random.default_rng([s.seed, 1]),
        )
        self._next_wind_s = 0.0
        self._t_offset_s = 0.0  # the harness's clock across firmware restarts
        self.last_state: RigidBodyState | None = None
        self.interface = interface
        if interface == "px4":
            self.server = Px4HilServer(
                lambda: self._dynamics(PX4_PHYSICS_HZ),
                port=PX4_PORT if json_port is None else json_port,
                on_state=self._on_state,
                on_restart=self._on_restart,
                seed=s.seed,
            )
        else:
            self.server = JsonPhysicsServer(
                self._dynamics,
                port=DEFAULT_PORT if json_port is None else json_port,
                on_state=self._on_state,
                on_restart=self._on_restart,
            )

    @property
    def home(self) -> str:
        """``--home`` for ArduPilot SITL: the harness's origin (lat, lon, alt m, heading)."""
        return f"{HOME_LAT_DEG},{HOME_LON_DEG},584,{self.world.start.yaw_deg:g}"

    @property
    def time_s(self) -> float:
        dyn = self.server.dynamics
        return self._t_offset_s + (dyn.time_s if dyn is not None else 0.0)

    def _dynamics(self, rate_hz: int) -> QuadDynamics:
        (start, yaw) = self._start
        self._next_wind_s = 0.0
        return QuadDynamics(rate_hz=rate_hz, start_ned_m=start, start_yaw_rad=yaw)

    def _on_state(self, state: RigidBodyState) -> None:
        windy = self.wind.std > 0.0 or any(self.wind.mean)
        if windy and state.time_s + 1e-9 >= self._next_wind_s:
            self._next_wind_s += WIND_PERIOD_S
            self.server.dynamics.set_wind(self.wind.update(WIND_PERIOD_S))
        self.last_state = state
        self.observe(state, self._t_offset_s + state.time_s)

    def _on_restart(self) -> None:
        t = self.time_s
        self._t_offset_s = t
        self.restart(t)
        log.warning("firmware restarted at t=%.2f s: vehicle back at the start", t)
        if self.journal is not None:
            self.journal.event("firmware_restart", t)

    def serve(
        self, duration_s: float | None = None, should_stop: Callable[[], bool] = lambda: False
    ) -> str:
        """Answer servo packets until ``duration_s`` of firmware time or ``should_stop()``."""
        stop = should_stop
        if duration_s is not None:

            def stop() -> bool:
                return should_stop() or self.time_s >= duration_s

        self.server.serve(stop)
        return "stopped" if should_stop() else "duration"

    def summary(self) -> SitlSummary:
        s = self.last_state
        return self.truth_summary(
            self.time_s,
            s.position_ned_m if s else (),
            self.server.counters(),
            {},
            {"frames_published": self.frames_published},
        )

    def close(self) -> None:
        if self.journal is not None:
            self.journal.close()
        self.server.close()
        self.close_camera()
