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
from sitl.camera import VirtualCamera
from sitl.config import SimulationConfig
from sitl.geometry import WorldGeometry
from sitl.mavlink_server import MavlinkServer
from sitl.mjpeg import MjpegServer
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


VEHICLE_RADIUS_M = 0.25


class SitlRunner:
    """``camera_port``: publish the virtual camera as MJPEG on http://127.0.0.1:PORT/stream.mjpg
    (None: no camera; 0: any free port)."""

    def __init__(
        self,
        world: World,
        cfg: SimulationConfig,
        tlog_path: Path | None = None,
        urls: list[str] | None = None,
        camera_port: int | None = None,
    ) -> None:
        self.world = world
        self.cfg = cfg
        self.vehicle = build_vehicle(world, cfg)
        self.autopilot = SimAutopilot(self.vehicle, ready_after_s=cfg.sitl.ready_after_s)
        if urls is None:
            urls = [u for u in (cfg.sitl.mavlink_udp, cfg.sitl.mavlink_tcp) if u]
        self.server = MavlinkServer(
            self.autopilot, urls, tlog_path, cfg.sitl.signing_key_file, cfg.sitl.require_signing
        )
        self.tick_s = 1.0 / cfg.sitl.autopilot_hz
        self.geometry = WorldGeometry(world)
        self.min_clearance_m = math.inf
        self.collisions: list[dict] = []
        self.trajectory: list[tuple] = []
        self._next_sample_s = 0.0
        self.camera = self.mjpeg = None
        self._next_frame_s = 0.0
        if camera_port is not None:
            self.camera = VirtualCamera(
                world, cfg.camera, cfg.sitl.camera, np.random.default_rng([cfg.sitl.seed, 2])
            )
            self.mjpeg = MjpegServer("127.0.0.1", camera_port)
            self.frames_published = 0

    @property
    def camera_url(self) -> str | None:
        return self.mjpeg.url if self.mjpeg else None

    def step(self) -> None:
        """One autopilot period: read sockets, fly, run the logic, send."""
        self.server.poll()
        s = self.vehicle.advance(self.vehicle.time_s + self.tick_s)
        self.autopilot.tick()
        self.server.flush()
        t = self.vehicle.time_s
        if t + 1e-9 >= self._next_sample_s:
            self._next_sample_s += 0.1
            self.trajectory.append(
                (
                    round(t, 2),
                    *(round(v, 3) for v in s.position_ned_m),
                    *(round(v, 3) for v in s.velocity_ned_m_s),
                )
            )
        if not s.on_ground:
            d = self.geometry.distance_m(s.position_ned_m, t)
            self.min_clearance_m = min(self.min_clearance_m, d)
            if d < VEHICLE_RADIUS_M and (
                not self.collisions or t - self.collisions[-1]["t_s"] > 1.0
            ):
                hit = self.geometry.nearest(s.position_ned_m, t)
                self.collisions.append(
                    {
                        "t_s": round(t, 2),
                        "with": hit.label,
                        "position_ned_m": [round(v, 2) for v in s.position_ned_m],
                    }
                )
                log.warning("collision with %s at t=%.2f s", hit.label, t)
        if self.camera is not None and t + 1e-9 >= self._next_frame_s:
            self._next_frame_s += 1.0 / self.cfg.camera.fps
            img = self.camera.render(s.position_ned_m, s.roll_rad, s.pitch_rad, s.yaw_rad, t).bgr
            self.mjpeg.publish(img, t)
            self.frames_published += 1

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

    def write_trajectory(self, path: Path) -> None:
        with open(path, "w") as fh:
            fh.write("t_s,north_m,east_m,down_m,vn_m_s,ve_m_s,vd_m_s\n")
            for row in self.trajectory:
                fh.write(",".join(str(v) for v in row) + "\n")

    def summary(self) -> dict:
        s = self.vehicle.state
        return {
            "world": self.world.name,
            "time_s": round(self.vehicle.time_s, 3),
            "collisions": self.collisions,
            "min_clearance_m": (
                round(self.min_clearance_m, 3) if math.isfinite(self.min_clearance_m) else None
            ),
            "final_position_ned_m": [round(v, 3) for v in s.position_ned_m],
            "autopilot": dict(self.autopilot.counters),
            "server": dict(self.server.counters),
        }

    def close(self) -> None:
        self.server.close()
        if self.mjpeg is not None:
            self.mjpeg.close()
            self.camera.release()
