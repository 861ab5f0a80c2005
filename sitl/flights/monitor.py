"""The truth about a vehicle flying in a world, whoever flies it (the simulated autopilot's
runner, or real firmware over its simulator interface): trajectory samples, clearance,
collisions and the goal, judged from the true state; and the virtual camera, rendered at its
frame rate from that state and published as MJPEG (the companion's camera) or to a sink."""

from __future__ import annotations

import dataclasses
import enum
import json
import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from beesight.sitl.config import SimulationConfig
from beesight.sitl.flights.journal import FlightJournal
from beesight.sitl.render.camera import VirtualCamera
from beesight.sitl.render.mjpeg import MjpegServer
from beesight.sitl.world.geometry import WorldGeometry
from beesight.sitl.world.model import World
from beesight.sitl.world.randomize import Conditions

log = logging.getLogger("beesight.sitl")

VEHICLE_RADIUS_M = 0.25
CHECK_PERIOD_S = 0.05  # collision and goal checks (5 cm at 1 m/s; walls are 20 cm thick)
SAMPLE_PERIOD_S = 0.1  # trajectory samples


class FlightEnd(enum.Enum):
    GOAL_REACHED = "goal_reached"
    COLLISION = "collision"
    TIMEOUT = "timeout"
    TAKEOFF_FAILED = "takeoff_failed"
    BLOCKED = "blocked"  # held short of a surface ahead: it will not move on
    COMPANION_ENDED = "companion_ended"  # the companion's loop stopped (its exit reason says why)
    MISSION_COMPLETE = "mission_complete"  # a mission script: every leg arrived
    MISSION_INCOMPLETE = "mission_incomplete"  # a mission script ended with a leg that did not


@dataclass(frozen=True)
class Sample:
    """The true vehicle state at ``t_s`` (NED, m and m/s) and its clearance to the world."""

    t_s: float
    pos: tuple[float, float, float]
    vel: tuple[float, float, float]
    yaw: float
    clearance_m: float


@dataclass(frozen=True)
class Collision:
    t_s: float
    label: str
    position_ned_m: tuple[float, float, float]


FrameSink = Callable[[np.ndarray, float, object], None]  # (BGR image, t_s, vehicle state)


@dataclass
class StageTimes:
    """Wall seconds the SITL spent per stage of its loop (``beesight bench sitl`` prints
    them per simulated second)."""

    render_s: float = 0.0
    physics_s: float = 0.0  # the vehicle: JSBSim and the flight controller
    autopilot_s: float = 0.0  # its logic, reading MAVLink and encoding the telemetry
    checks_s: float = 0.0  # the monitor's truth checks and samples

    def since(self, start: StageTimes) -> StageTimes:
        """The time spent after ``start`` (a copy taken earlier)."""
        return StageTimes(
            self.render_s - start.render_s,
            self.physics_s - start.physics_s,
            self.autopilot_s - start.autopilot_s,
            self.checks_s - start.checks_s,
        )


@dataclass(frozen=True)
class SitlSummary:
    """What ``sitl_summary.json`` holds at the end of a standalone SITL's run."""

    world: str
    conditions: dict[str, Any]
    time_s: float
    collisions: list[dict[str, Any]]  # t_s, with, position_ned_m
    goal_reached_s: float | None
    min_clearance_m: float | None
    final_position_ned_m: list[float]
    autopilot: dict[str, int]  # the simulated autopilot's counters
    message_rates_hz: dict[str, float]  # per message id, as clients asked at the end
    server: dict[str, int]  # the MAVLink endpoints' counters

    def write(self, path: Path) -> None:
        path.write_text(json.dumps(dataclasses.asdict(self), indent=2))

    @classmethod
    def read(cls, path: Path) -> SitlSummary:
        return cls(**json.loads(path.read_text()))


class WorldMonitor:
    """See the module docstring. ``observe(state, t)`` after each period of whatever flies
    the vehicle: the checks run every ``CHECK_PERIOD_S``, the camera every frame period.

    ``camera_port``: publish the virtual camera as MJPEG on http://127.0.0.1:PORT/stream.mjpg
    (None: no MJPEG; 0: any free port). ``frame_sink(image, t_s, state)`` also receives every
    rendered frame (the lockstep SITL's virtual camera). ``stop_at_collision`` ends the run
    (``end``) at the first collision; otherwise collisions are logged and it flies on.
    ``on_goal`` is called once when the vehicle reaches the world's goal. ``world`` and
    ``cfg`` are the randomized ones, ``conditions`` what the seed drew."""

    def __init__(
        self,
        world: World,
        cfg: SimulationConfig,
        conditions: Conditions,
        journal: FlightJournal | None = None,
        camera_port: int | None = None,
        frame_sink: FrameSink | None = None,
        with_camera: bool = False,
        stop_at_collision: bool = False,
        on_goal: Callable[[], None] | None = None,
        max_samples: int | None = None,
    ) -> None:
        self.world = world
        self.cfg = cfg
        self.conditions = conditions  # what the seed drew (world.randomize.randomized)
        self.geometry = WorldGeometry(world)
        self.min_clearance_m = math.inf
        self.collisions: list[Collision] = []
        self.samples: deque[Sample] = deque(maxlen=max_samples)
        self.stop_at_collision = stop_at_collision
        self.stop_at_goal = True  # the goal ends the run (a mission script decides instead)
        self.journal = journal
        self.on_goal = on_goal
        self.end: FlightEnd | None = None
        self.goal_reached_s: float | None = None
        self._next_sample_s = 0.0
        self._next_check_s = 0.0
        self.camera = self.mjpeg = None
        self.frame_sink = frame_sink
        self._next_frame_s = 0.0
        self.frames_published = 0
        self.stage_wall_s = StageTimes()  # bench sitl prints them
        if camera_port is not None or frame_sink is not None or with_camera:
            self.camera = VirtualCamera(
                world, cfg.camera, cfg.sitl.camera, np.random.default_rng([cfg.sitl.seed, 2])
            )
        if camera_port is not None:
            self.mjpeg = MjpegServer("127.0.0.1", camera_port)

    @property
    def camera_url(self) -> str | None:
        return self.mjpeg.url if self.mjpeg else None

    def observe(self, s, t: float) -> None:
        """The true state ``s`` at time ``t``: checks and samples when due, then the camera."""
        stage = self.stage_wall_s
        w1 = time.perf_counter()
        if t + 1e-9 >= self._next_check_s:
            self._next_check_s += CHECK_PERIOD_S
            self._check(s, t)
            stage.checks_s += time.perf_counter() - w1
        if self.camera is not None and t + 1e-9 >= self._next_frame_s:
            w2 = time.perf_counter()
            self._next_frame_s += 1.0 / self.cfg.camera.fps
            img = self.camera.render(s.position_ned_m, s.roll_rad, s.pitch_rad, s.yaw_rad, t).bgr
            if self.mjpeg is not None:
                self.mjpeg.publish(img, t)
            self.frames_published += 1
            stage.render_s += time.perf_counter() - w2
            if self.frame_sink is not None:
                self.frame_sink(img, t, s)

    def restart(self, t: float) -> None:
        """The flying side restarted its clock at ``t`` (a firmware reboot): the checks and
        the camera are next due from then on; what was recorded stays."""
        self._next_check_s = self._next_sample_s = self._next_frame_s = t

    def _check(self, s, t: float) -> None:
        hit = self.geometry.nearest(s.position_ned_m, t)
        if t + 1e-9 >= self._next_sample_s:
            self._next_sample_s += SAMPLE_PERIOD_S
            sample = Sample(t, s.position_ned_m, s.velocity_ned_m_s, s.yaw_rad, hit.distance_m)
            self.samples.append(sample)
            if self.journal is not None:
                self.journal.sample(sample)
        if s.on_ground:
            return
        self.min_clearance_m = min(self.min_clearance_m, hit.distance_m)
        if hit.distance_m < VEHICLE_RADIUS_M and (
            not self.collisions or t - self.collisions[-1].t_s > 1.0
        ):
            self.collisions.append(Collision(t, hit.label, s.position_ned_m))
            log.warning("collision with %s at t=%.2f s", hit.label, t)
            if self.journal is not None:
                self.journal.event(
                    "collision",
                    t,
                    label=hit.label,
                    position_ned_m=[round(v, 2) for v in s.position_ned_m],
                )
            if self.stop_at_collision and self.end is None:
                self.end = FlightEnd.COLLISION
        goal = self.world.goal
        if goal is not None and self.goal_reached_s is None and goal.reached(s.position_ned_m):
            self.goal_reached_s = t
            if self.journal is not None:
                self.journal.event("goal", t)
            if self.end is None and self.stop_at_goal:
                self.end = FlightEnd.GOAL_REACHED
            if self.on_goal is not None:
                self.on_goal()

    def truth_summary(
        self,
        time_s: float,
        final_position_ned_m,
        autopilot: dict,
        message_rates_hz: dict,
        server: dict,
    ) -> SitlSummary:
        """The run's ``sitl_summary.json``: the truth this monitor kept (collisions, goal,
        clearance, conditions) with what flew the vehicle says of itself."""
        return SitlSummary(
            world=self.world.name,
            conditions=self.conditions.as_dict(),
            time_s=round(time_s, 3),
            collisions=[
                {
                    "t_s": round(c.t_s, 2),
                    "with": c.label,
                    "position_ned_m": [round(v, 2) for v in c.position_ned_m],
                }
                for c in self.collisions
            ],
            goal_reached_s=self.goal_reached_s,
            min_clearance_m=(
                round(self.min_clearance_m, 3) if math.isfinite(self.min_clearance_m) else None
            ),
            final_position_ned_m=[round(v, 3) for v in final_position_ned_m],
            autopilot=autopilot,
            message_rates_hz=message_rates_hz,
            server=server,
        )

    def close_camera(self) -> None:
        if self.mjpeg is not None:
            self.mjpeg.close()
        if self.camera is not None:
            self.camera.release()
