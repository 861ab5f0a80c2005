"""The standalone SITL: world + vehicle + simulated autopilot served over MAVLink, in real
time (optionally scaled) or lockstep (as fast as the CPU allows)."""

from __future__ import annotations

import csv
import logging
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from beesight.sitl.autopilot.ardupilot import SimAutopilot
from beesight.sitl.autopilot.mavlink_server import MavlinkServer
from beesight.sitl.autopilot.px4 import SimPx4Autopilot
from beesight.sitl.config import SimulationConfig
from beesight.sitl.flights.journal import TRAJECTORY_COLUMNS, FlightJournal, trajectory_row
from beesight.sitl.flights.monitor import FrameSink, SitlSummary, WorldMonitor
from beesight.sitl.vehicle.simulated import SimVehicle, Wind
from beesight.sitl.world.model import World
from beesight.sitl.world.randomize import randomized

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


def build_autopilot(vehicle: SimVehicle, cfg: SimulationConfig) -> SimAutopilot:
    """The simulated autopilot of ``[sitl] autopilot``: ArduCopter or PX4."""
    if cfg.sitl.autopilot == "px4":
        return SimPx4Autopilot(
            vehicle,
            ready_after_s=cfg.sitl.ready_after_s,
            offboard_loss_action=cfg.sitl.px4_offboard_loss_action,
        )
    return SimAutopilot(vehicle, ready_after_s=cfg.sitl.ready_after_s)


# PX4 SITL's MAVLink: it sends the offboard/API link to 14540 and the GCS link to 14550
# (from its own ports 14580 and 18570; a client listens and PX4 answers the sender)
PX4_URLS = ("udpout:127.0.0.1:14540", "udpout:127.0.0.1:14550")


class SitlRunner(WorldMonitor):
    """World + vehicle + simulated autopilot, stepped one autopilot period at a time, served
    over MAVLink on the given endpoints (sockets, or in-memory ends for the lockstep SITL);
    the truth checks and the camera, and the arguments for them, are the
    :class:`WorldMonitor`'s."""

    def __init__(
        self,
        world: World,
        cfg: SimulationConfig,
        tlog_path: Path | None = None,
        urls: list | None = None,
        camera_port: int | None = None,
        frame_sink: FrameSink | None = None,
        stop_at_collision: bool = False,
        on_goal: Callable[[], None] | None = None,
        max_samples: int | None = None,
        with_camera: bool = False,
        journal: FlightJournal | None = None,
    ) -> None:
        # the seed's conditions (start, camera, gusts, textures, obstacle timing)
        cfg, world, conditions = randomized(cfg, world)
        self.vehicle = build_vehicle(world, cfg)
        self.autopilot = build_autopilot(self.vehicle, cfg)
        if urls is None and cfg.sitl.autopilot == "px4":
            urls = list(PX4_URLS)
        if urls is None:
            urls = [u for u in (cfg.sitl.mavlink_udp, cfg.sitl.mavlink_tcp) if u]
        self.server = MavlinkServer(
            self.autopilot, urls, tlog_path, cfg.sitl.signing_key_file, cfg.sitl.require_signing
        )
        if journal is not None:
            self.server.on_message = self._journal_command
        self._journalled_mode = None
        self.tick_s = 1.0 / cfg.sitl.autopilot_hz
        self._next_tick_s = self.tick_s
        WorldMonitor.__init__(
            self,
            world,
            cfg,
            conditions,
            journal=journal,
            camera_port=camera_port,
            frame_sink=frame_sink,
            with_camera=with_camera,
            stop_at_collision=stop_at_collision,
            on_goal=on_goal,
            max_samples=max_samples,
        )

    @property
    def time_s(self) -> float:
        return self.vehicle.time_s

    @property
    def next_period_s(self) -> float:
        """When the autopilot next runs its logic and telemetry (and the camera may render)."""
        return self._next_tick_s

    def step(self) -> None:
        """One physics step (real time: the sockets are read before each)."""
        self.run_until(self.vehicle.time_s + self.vehicle.dt_s)

    def run_until(self, t_s: float) -> None:
        """Physics steps up to ``t_s``. Incoming MAVLink is read before the first step and
        after every autopilot period, as ArduCopter reads it at 400 Hz (ArduCopter/Copter.cpp,
        ``scheduler_tasks``: ``SCHED_TASK_CLASS(GCS, ..., update_receive, 400, 180, 102)``):
        in lockstep nothing else can arrive in between, since the companion is waiting for
        this call to return, so the steps run back to back. A new target is flown from the
        next flight-controller update; the autopilot's logic and telemetry run every
        autopilot period (``[sitl] autopilot_hz``), then the checks, samples and the camera
        when due."""
        stage = self.stage_wall_s
        vehicle = self.vehicle
        dynamics = vehicle.dynamics
        end = t_s - 0.5 * vehicle.dt_s
        clock = time.perf_counter
        w0 = clock()
        if self.server.poll():
            self.autopilot.update_target()
        w1 = clock()
        stage.autopilot_s += w1 - w0
        while dynamics.time_s < end:
            vehicle.step()
            if dynamics.time_s + 1e-9 >= self._next_tick_s:
                w2 = clock()
                stage.physics_s += w2 - w1
                self._period()
                w3 = clock()
                if self.server.poll():
                    self.autopilot.update_target()
                w1 = clock()
                stage.autopilot_s += w1 - w3
        stage.physics_s += clock() - w1

    def _period(self) -> None:
        """The autopilot period: logic, telemetry out, then checks, samples, camera."""
        w0 = time.perf_counter()
        vehicle = self.vehicle
        s = vehicle.advance(vehicle.time_s)  # the full truth state, once per period
        self._next_tick_s += self.tick_s
        self.autopilot.tick()
        self._journal_mode()
        self.server.flush()
        self.stage_wall_s.autopilot_s += time.perf_counter() - w0
        self.observe(s, vehicle.time_s)

    def _journal_command(self, msg) -> None:
        """Every command and setpoint that reaches the autopilot, with its sender, and each
        mode change it makes: what was commanded after a pilot's takeover, from outside."""
        kind = msg.get_type()
        if kind not in ("COMMAND_LONG", "COMMAND_INT", "SET_MODE", "SET_POSITION_TARGET_LOCAL_NED"):
            return
        fields = {"msg": kind, "sys": msg.get_srcSystem(), "comp": msg.get_srcComponent()}
        if kind.startswith("COMMAND"):
            fields["command"] = int(msg.command)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            fields["moving"] = abs(msg.vx) + abs(msg.vy) + abs(msg.vz) + abs(msg.yaw_rate) > 1e-6
        self.journal.event("rx", self.vehicle.time_s, **fields)

    def _journal_mode(self) -> None:
        ap = self.autopilot
        if self.journal is not None and (ap.mode, ap.armed) != self._journalled_mode:
            self._journalled_mode = (ap.mode, ap.armed)
            self.journal.event("mode", self.vehicle.time_s, mode=ap.mode_label, armed=ap.armed)

    def take_over(self, mode: str, why: str) -> None:
        """Switch the autopilot's mode as a safety pilot would (the end of a test range)."""
        self.autopilot.set_mode(self.autopilot.mode_number(mode))
        self.autopilot.statustext(f"SITL: {why}, {mode}")
        log.info("%s: autopilot switched to %s", why, mode)
        if self.journal is not None:
            self.journal.event("take_over", self.vehicle.time_s, mode=mode, why=why)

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

    def write_trajectory(self, path: Path, t0_s: float = 0.0) -> None:
        write_trajectory(path, [s for s in self.samples if s.t_s >= t0_s - 1e-9], t0_s)

    def summary(self) -> SitlSummary:
        return self.truth_summary(
            self.vehicle.time_s,
            self.vehicle.state.position_ned_m,
            dict(self.autopilot.counters),
            # the rate each message streams at when the run ended (as clients asked for)
            {
                str(msg_id): round(1.0 / interval, 3)
                for msg_id, interval in self.autopilot.intervals_s.items()
            },
            dict(self.server.counters),
        )

    def close(self) -> None:
        if self.journal is not None:
            self.journal.close()
        self.server.close()
        if self.mjpeg is not None:
            self.mjpeg.close()
            self.camera.release()


def write_trajectory(path: Path, samples, t0_s: float = 0.0) -> None:
    """Samples as CSV, times from ``t0_s``."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TRAJECTORY_COLUMNS)
        for s in samples:
            w.writerow(trajectory_row(s, t0_s))
