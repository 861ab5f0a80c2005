"""The standalone SITL: world + vehicle + simulated autopilot served over MAVLink, in real
time (optionally scaled) or lockstep (as fast as the CPU allows)."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sitl.autopilot import SimAutopilot
from sitl.config import SimulationConfig
from sitl.mavlink_server import MavlinkServer
from sitl.vehicle import SimVehicle, Wind
from sitl.world import World

log = logging.getLogger("beesight.sitl")


def build_vehicle(world: World, cfg: SimulationConfig) -> SimVehicle:
    s = cfg.sitl
    n, e, _ = world.start.position_ned_m
    wind = Wind(
        s.wind.mean_ned_m_s,
        s.wind.gust_std_m_s,
        s.wind.gust_time_constant_s,
        np.random.default_rng([s.seed, 1]),
    )
    return SimVehicle(
        (n, e, 0.0), math.radians(world.start.yaw_deg), s.physics_hz, s.control_hz, wind=wind
    )


class SitlRunner:
    def __init__(
        self,
        world: World,
        cfg: SimulationConfig,
        tlog_path: Path | None = None,
        urls: list[str] | None = None,
    ) -> None:
        self.world = world
        self.cfg = cfg
        self.vehicle = build_vehicle(world, cfg)
        self.autopilot = SimAutopilot(self.vehicle, ready_after_s=cfg.sitl.ready_after_s)
        if urls is None:
            urls = [u for u in (cfg.sitl.mavlink_udp, cfg.sitl.mavlink_tcp) if u]
        self.server = MavlinkServer(self.autopilot, urls, tlog_path)
        self.tick_s = 1.0 / cfg.sitl.autopilot_hz

    def step(self) -> None:
        """One autopilot period: read sockets, fly, run the logic, send."""
        self.server.poll()
        self.vehicle.advance(self.vehicle.time_s + self.tick_s)
        self.autopilot.tick()
        self.server.flush()

    def run(
        self,
        duration_s: float | None = None,
        speedup: float = 1.0,
        lockstep: bool = False,
        should_stop: Callable[[], bool] = lambda: False,
    ) -> str:
        """Run until ``duration_s`` of simulated time, or ``should_stop()``; returns why."""
        wall0 = time.monotonic()
        sim0 = self.vehicle.time_s
        while True:
            if duration_s is not None and self.vehicle.time_s - sim0 >= duration_s:
                return "duration"
            if should_stop():
                return "stopped"
            if not lockstep:
                ahead = (self.vehicle.time_s - sim0) / speedup - (time.monotonic() - wall0)
                if ahead > 0:
                    time.sleep(min(ahead, 0.05))
                    continue
            self.step()

    def close(self) -> None:
        self.server.close()
