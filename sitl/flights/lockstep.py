"""The lockstep SITL's adapters for the companion: a simulated clock whose waits step the
simulation, and the virtual camera behind the companion's ``Camera`` interface.

The companion's own mission and avoidance loop run on these unchanged; this module is the
whole difference between a lockstep flight and a board (with the in-memory MAVLink
transport of :mod:`companion.mavlink.transport`): the transport, the camera source and the clock.

Simulated time passes only while the companion waits (for a frame, a message, a timeout)
or when it reports compute time (``Clock.spent``), which is charged by
``[sitl] compute_latency``: ``fixed`` (``compute_latency_ms``, by default a Pi 4's p99:
:data:`sitl.config.BOARD_LATENCY_MS`), ``measured`` (the wall time of the companion's
per-frame path, timed on this machine before the flight: see :func:`measure_compute_s`; it
depends on the machine and its load) or ``off``. The charge is rounded up to the physics step
(2.5 ms at 400 Hz), the simulation's step and the rate at which the simulated autopilot reads
MAVLink, so with ``fixed`` or ``off`` a seed repeats exactly on any machine.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from beesight.companion.mavlink.link import MavlinkLink
from beesight.companion.mavlink.tlog import TLOG_EPOCH_US
from beesight.companion.mavlink.transport import memory_pipe
from beesight.control.controller import AvoidanceController, build_evaluator
from beesight.sitl.config import SimulationConfig
from beesight.sitl.flights.runner import SitlRunner
from beesight.sitl.render.camera import VirtualCamera
from beesight.sitl.world.model import World
from beesight.vision.pipeline import VisionPipeline
from beesight.vision.translation import CameraVelocity
from beesight.vision.types import BodyRates, Frame

CALIBRATION_FRAMES = 20


class SimClock:
    """The companion's :class:`~companion.clock.Clock` on the SITL's simulated time."""

    def __init__(self, runner: SitlRunner, charge_s: float = 0.0) -> None:
        self.runner = runner
        self.charge_s = charge_s  # simulated seconds per processed frame
        self._timers: list[_SimTimer] = []

    def now(self) -> float:
        return self.runner.time_s

    def every(self, period_s: float, fn: Callable[[], None]) -> _SimTimer:
        timer = _SimTimer(self.now() + period_s, period_s, fn)
        self._timers.append(timer)
        return timer

    def _next_timer_s(self) -> float:
        self._timers = [t for t in self._timers if not t.cancelled]
        return min((t.due_s for t in self._timers), default=math.inf)

    def _fire_timers(self) -> None:
        now = self.now()
        for t in list(self._timers):
            if not t.cancelled and t.due_s <= now + 1e-9:
                t.due_s += t.period_s
                t.fn()

    def wait(self, timeout_s: float, ready: Callable[[], bool] | None = None) -> None:
        """Step the simulation until ``ready()`` or ``timeout_s`` of simulated time."""
        runner = self.runner
        dynamics = runner.vehicle.dynamics
        deadline = dynamics.time_s + timeout_s
        # frames and messages for the companion appear only at autopilot periods: run to the
        # next one (or the deadline) at a time, and look again
        while dynamics.time_s < deadline - 1e-9:
            if ready is not None and ready():
                return
            runner.run_until(min(deadline, runner.next_period_s, self._next_timer_s()))
            self._fire_timers()

    def sleep(self, seconds: float) -> None:
        self.wait(seconds)

    def spent(self, wall_s: float) -> None:
        if self.charge_s > 0.0:
            self.wait(self.charge_s)

    def unix_s(self) -> float:
        return TLOG_EPOCH_US / 1e6 + self.runner.time_s


@dataclass
class _SimTimer:
    """A timer on simulated time: fired by :meth:`SimClock.wait` as time passes."""

    due_s: float
    period_s: float
    fn: Callable[[], None]
    cancelled: bool = False

    def cancel(self) -> None:
        self.cancelled = True


class SimCamera:
    """The virtual camera as the companion sees a camera: the newest frame, stamped with
    the simulated time it was rendered at; ``wait`` passes simulated time until one comes.
    ``publish`` is the runner's frame sink."""

    def __init__(self, clock: SimClock) -> None:
        self.clock = clock
        self.alive = True
        self.reason = ""
        self._frame: Frame | None = None
        self._fresh = False
        self._index = 0

    def publish(self, image, t_s: float) -> None:
        self._frame = Frame(image, t_s, self._index)
        self._index += 1
        self._fresh = True

    def latest(self) -> Frame | None:
        if not self._fresh:
            return None
        self._fresh = False
        return self._frame

    def wait(self, timeout_s: float) -> bool:
        self.clock.wait(timeout_s, lambda: self._fresh)
        return self._fresh

    def close(self) -> None:
        self.alive = False


def measure_compute_s(
    cfg: SimulationConfig, world: World, camera: VirtualCamera, frames: int = CALIBRATION_FRAMES
) -> float:
    """Wall seconds of the companion's per-frame path (vision with derotation and sidestep
    compensation, then the controller) on this machine: frames rendered along the start
    heading at cruise height, through a fresh pipeline and controller of the same
    configuration; the lower quartile of the timed frames. A shared machine's noise only
    ever adds time, so the lower quartile is what the path itself costs here, and it is
    stable enough that two runs charge the same latency."""
    pipeline = VisionPipeline(cfg.vision, cfg.camera.model())
    controller = AvoidanceController(cfg.control, build_evaluator(cfg.control))
    n, e, _ = world.start.position_ned_m
    yaw = math.radians(world.start.yaw_deg)
    height = cfg.control.altitude.target_height_m
    period = 1.0 / cfg.camera.fps
    speed = cfg.control.nearness.reference_forward_m_s
    times = []
    for i in range(frames):
        t = i * period
        step_m = speed * t
        pos = (n + step_m * math.cos(yaw), e + step_m * math.sin(yaw), -height)
        image = camera.render(pos, 0.0, 0.0, yaw, t).bgr
        w0 = time.perf_counter()
        rf = pipeline.process(
            Frame(image, t, i), BodyRates(0.0, 0.0, 0.0), CameraVelocity(speed, 0.0, 0.0)
        )
        controller.step(rf, t, height)
        times.append(time.perf_counter() - w0)
    timed = times[2:] if len(times) > 2 else times  # the first frames warm caches up
    return statistics.quantiles(timed, n=4)[0] if len(timed) > 1 else timed[0]


def charged_latency_s(cfg: SimulationConfig, measured_s: float | None) -> float:
    """Simulated seconds charged per frame: the configured latency (or the measured compute)
    rounded up to the physics step."""
    mode = cfg.sitl.compute_latency
    if mode == "off":
        return 0.0
    raw = cfg.sitl.compute_latency_ms / 1000.0 if mode == "fixed" else (measured_s or 0.0)
    tick = 1.0 / cfg.sitl.physics_hz
    return math.ceil(raw / tick - 1e-9) * tick


@dataclass
class LockstepRig:
    """A SITL world with the companion's three adapters attached: its link (over an
    in-memory MAVLink transport), its camera and its clock. Hand ``link`` and ``camera`` to
    :class:`companion.mission.Mission` (or an ``AvoidanceLoop``) as a board would hand it a
    serial port and a V4L2 camera."""

    runner: SitlRunner
    clock: SimClock
    link: MavlinkLink
    camera: SimCamera
    measured_compute_s: float | None

    def close(self) -> None:
        self.link.close()
        self.runner.close()


def build_rig(
    cfg: SimulationConfig,
    world: World,
    out: Path | None = None,
    max_samples: int | None = None,
    frame_sink: Callable[[SimCamera], Callable] | None = None,
) -> LockstepRig:
    """The lockstep SITL for ``world``: the runner stops at the first collision; ``out``
    receives sim.tlog (the autopilot's side) and companion.tlog (the companion's).
    ``frame_sink(camera)`` may wrap the camera's publish (to probe the truth per frame)."""
    clock_box: list[SimClock] = []
    companion_end, autopilot_end = memory_pipe(lambda t, ready: clock_box[0].wait(t, ready))
    runner = SitlRunner(
        world,
        cfg,
        tlog_path=out / "sim.tlog" if out else None,
        urls=[autopilot_end],
        stop_at_collision=True,
        max_samples=max_samples,
        with_camera=True,
    )
    measured = (
        measure_compute_s(cfg, world, runner.camera)
        if cfg.sitl.compute_latency == "measured"
        else None
    )
    clock = SimClock(runner, charged_latency_s(cfg, measured))
    clock_box.append(clock)
    camera = SimCamera(clock)
    sink = frame_sink(camera) if frame_sink is not None else None
    runner.frame_sink = sink or (lambda image, t_s, state: camera.publish(image, t_s))
    link = MavlinkLink(
        companion_end,
        cfg.companion.link,
        clock,
        tlog_path=out / "companion.tlog" if out else None,
        url="memory",
    )
    return LockstepRig(runner, clock, link, camera, measured)


__all__ = [
    "LockstepRig",
    "SimCamera",
    "SimClock",
    "build_rig",
    "charged_latency_s",
    "measure_compute_s",
]
