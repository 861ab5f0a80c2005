"""A small mission-scripting API around the companion process.

    from beesight.companion.mission import Mission

    with Mission("udpout:127.0.0.1:14550", camera="http://127.0.0.1:8080/stream.mjpg") as m:
        m.engage(1.5)  # a position estimate, GUIDED / OFFBOARD, armed, at 1.5 m
        m.avoid(seconds=20)
        m.land()

Every wait times out (MissionError) and honours a stop request (StopRequested); every exit
runs the guard's stop path. The lockstep SITL hands in its own link and camera."""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

from beesight.companion.clock import Clock, MonotonicClock
from beesight.companion.config import BeesightConfig, load_config
from beesight.companion.loop.avoidance import AvoidanceLoop, ExitReason, FrameListener
from beesight.companion.loop.camera import Camera, DeviceRequest, open_camera
from beesight.companion.loop.guard import (
    Phase,
    PilotTookOver,
    StopRequested,
    VehicleGuard,
    limits_from,
)
from beesight.companion.loop.signals import StopSignals
from beesight.companion.loop.stats import LoopSummary
from beesight.companion.loop.stream import SetpointStream
from beesight.companion.mavlink.link import LinkError, MavlinkLink
from beesight.companion.mavlink.modes import Autopilot
from beesight.companion.mission.errors import MissionError
from beesight.companion.mission.navigation import Callback, Navigator
from beesight.companion.mission.outcomes import LegResult, MissionEvent
from beesight.companion.mission.preflight import check_failsafes
from beesight.companion.mission.run_dir import log_to, open_run_dir, remove_log
from beesight.companion.mission.startup import arm, set_mode
from beesight.companion.mission.takeoff import land, take_off
from beesight.companion.telemetry.sinks import TelemetrySinks

log = logging.getLogger("beesight.mission")


class Mission:
    def __init__(
        self,
        connect: str | MavlinkLink,
        camera: str | Camera | None = None,
        config: str | Path | BeesightConfig | None = None,
        log_dir: Path | None = None,
        print_status: bool = True,
        write_logs: bool = True,
        clock: Clock | None = None,
        on_event: Callback | None = None,
        live: tuple[str, int] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> None:
        """``on_event``: called with each :class:`MissionEvent` (engaged, held, blocked,
        arrived, pilot took over, ...) as it happens; all are kept in ``events``. ``live``:
        (host, port) of a Foxglove WebSocket server to serve the telemetry on.
        ``should_stop``: the harness's "the flight is over" (a collision in the SITL)."""
        self.cfg = config if isinstance(config, BeesightConfig) else load_config(config)
        self.events: list[MissionEvent] = []
        self.on_event = on_event
        self.should_stop = should_stop
        self.listeners: tuple[FrameListener, ...] = ()  # on every avoidance loop it runs
        self.nav = Navigator(self)
        self._loops = 0
        self.startup: list[tuple[str, float]] = []  # (step, seconds) as the mission started
        self.first_setpoint_s: float | None = None
        self._upkeep = None
        self.clock: Clock | None = clock or (
            connect.clock if isinstance(connect, MavlinkLink) else None
        )
        self.log_dir: Path | None = None
        self._log_handler: logging.Handler | None = None
        self.run_dir = None
        if write_logs:
            self.run_dir = open_run_dir(log_dir, Path(self.cfg.companion.log_dir))
            self.log_dir = self.run_dir.path
            self._log_handler = log_to(self.log_dir / "companion.log", lambda: self.clock)
            self.run_dir.report_previous()
        self.guard: VehicleGuard | None = None
        self.telemetry = TelemetrySinks.none()
        self._signals = StopSignals(self._on_signal)
        try:
            if isinstance(connect, MavlinkLink):
                self.link = connect
            else:
                self.link = MavlinkLink.open(
                    connect,
                    self.cfg.companion.link,
                    clock=clock,
                    tlog_path=self.log_dir / "companion.tlog" if self.log_dir else None,
                )
            self.clock = self.link.clock or MonotonicClock()
            self.telemetry = TelemetrySinks.for_run(self.cfg, self.clock, self.log_dir, live)
            unfinished = self.run_dir is not None and self.run_dir.previous_unfinished is not None
            self.guard = VehicleGuard(
                self.link, self.cfg.companion.failsafe, limits_from(self.cfg), unfinished
            )
            self._start_link()
        except BaseException:
            self.telemetry.close()
            if self._upkeep is not None:
                self._upkeep.cancel()
            self._signals.restore()
            self._remove_log_handler()
            raise
        self.camera_source = camera if isinstance(camera, str) or camera is None else None
        self.camera: Camera | None = None if isinstance(camera, str) else camera
        self.print_status = print_status
        self.loop: AvoidanceLoop | None = None
        self._stop = False
        self.last_summary: LoopSummary | None = None

    def emit(self, event: MissionEvent) -> None:
        """Record ``event`` and tell the script's ``on_event``."""
        self.events.append(event)
        if self.on_event is not None:
            self.on_event(event)

    def _start_link(self) -> None:
        """The autopilot's heartbeat, its streams, our heartbeat and the streams' upkeep from
        a timer, and setpoints streaming for as long as the mission lives (PX4: zero velocity
        whenever nothing is commanded), whatever the mission is doing or waiting for."""
        t0 = self.clock.now()
        self.link.wait_heartbeat()
        self._step("autopilot heartbeat", t0)
        t0 = self.clock.now()
        self.link.request_streams(confirm=True)
        self._step("telemetry streams requested", t0)
        self._upkeep = self.clock.every(0.5, self._keep_link)
        rate = self.cfg.companion.setpoint_rate_hz
        self.stream = SetpointStream(self.link, rate, self.clock, self.guard)
        self.guard.stream = self.stream
        self.stream.start()

    def _step(self, name: str, t0: float) -> None:
        seconds = self.clock.now() - t0
        self.startup.append((name, seconds))
        log.info("start-up: %s in %.3f s", name, seconds)

    def _keep_link(self) -> None:
        self.link.heartbeat()
        self.link.maintain_streams()
        self.link.persist_signing()

    @property
    def state(self):
        return self.link.state

    def wait_for(
        self,
        what: str,
        cond: Callable[[], bool],
        timeout_s: float,
        raise_on_timeout: bool = True,
        every: Callable[[], None] | None = None,
    ) -> None:
        """Until ``cond()``, polling the link; ``every()`` runs on each pass. A stop request
        (a signal) raises StopRequested from here, whatever the mission is waiting for."""
        deadline = self.clock.now() + timeout_s
        while self.clock.now() < deadline:
            self.guard.check()
            self.link.heartbeat()
            self.link.poll(block_s=0.05)
            if every is not None:
                every()
            if cond():
                return
        if raise_on_timeout:
            raise MissionError(f"{what}: not within {timeout_s:g} s")

    def _on_signal(self, name: str) -> None:
        """SIGINT / SIGTERM at any phase: the guard is asked to stop; every wait then raises
        StopRequested and the stop path runs on the way out (``close``)."""
        log.warning("signal %s: stopping", name)
        self._stop = True
        if self.guard is None:
            raise StopRequested(f"signal {name}")  # nothing commanded yet: leave at once
        self.guard.request_stop(f"signal {name}")
        if self.loop is not None:
            self.loop.stop_requested = True

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """Until the autopilot reports a position estimate (LOCAL_POSITION_NED)."""
        self.wait_for("autopilot ready (position estimate)", self.link.position_ok, timeout_s)

    @property
    def is_px4(self) -> bool:
        return self.state.kind is Autopilot.PX4

    def set_mode(self, name: str, timeout_s: float = 5.0) -> None:
        """Switch the autopilot's mode (:func:`companion.mission.startup.set_mode`)."""
        set_mode(
            self, name, self.run_dir is not None and self.run_dir.previous_unfinished, timeout_s
        )

    def arm(self, timeout_s: float = 10.0) -> None:
        """Arm, retrying while refused, and mark home (:func:`companion.mission.startup.arm`)."""
        arm(self, timeout_s)
        self.nav.mark_home()

    def engage(self, height_m: float, ready_timeout_s: float = 60.0) -> None:
        """The start-up: a position estimate, the engaged mode (GUIDED / OFFBOARD), armed,
        climbed to ``height_m``."""
        self.wait_ready(ready_timeout_s)
        self.set_mode(self.state.kind.engaged_mode)
        self.arm()
        self.takeoff(height_m)

    def takeoff(self, height_m: float, timeout_s: float = 30.0) -> None:
        """Climb to ``height_m``, watched all the way
        (:func:`companion.mission.takeoff.take_off`)."""
        take_off(self, height_m, timeout_s)

    def preflight(self, strict: bool = False) -> list:
        """Read the autopilot's own setpoint-loss failsafes and log what they allow
        (:mod:`companion.mission.preflight`); ``strict``: MissionError when one allows longer
        uncommanded flight than ``[companion.failsafe] max_uncommanded_s``."""
        findings = check_failsafes(self)
        bad = [f.text for f in findings if not f.ok]
        if bad and strict:
            raise MissionError("pre-flight (--strict): " + "; ".join(bad))
        return findings

    def avoid(
        self,
        seconds: float | None = None,
        until: Callable[[], bool] | None = None,
        record: Path | None = None,
        listeners: tuple[FrameListener, ...] = (),
        controller=None,
        course: Callable | None = None,
    ) -> ExitReason:
        """Run the avoidance loop (camera -> flow -> fuzzy -> setpoints); ``listeners`` see
        every processed frame (and the mission's own ``listeners``); ``controller`` replaces
        the configured control stage; ``course``: a leg's line (see :meth:`fly_to`). Ends
        ``pilot_took_over`` when the pilot changes the mode; refused once they have."""
        self.guard.check()
        if self.guard.took_over:
            raise PilotTookOver(f"avoid: the pilot took over (mode {self.state.mode})")
        if self.camera is None:
            if self.camera_source is None:
                raise MissionError("avoid: no camera source given")
            t0 = self.clock.now()
            c = self.cfg.camera
            self.camera = open_camera(
                self.camera_source,
                self.clock,
                c.fps,
                DeviceRequest(c.width_px, c.height_px, c.fps, c.fourcc),
            )
            self._step("camera opened", t0)
        t0 = self.clock.now()
        self.loop = AvoidanceLoop(
            self.cfg,
            self.link,
            self.camera,
            self.log_dir,
            clock=self.clock,
            print_status=self.print_status,
            record_path=record,
            listeners=(*self.listeners, *listeners, *self.telemetry.listeners),
            controller=controller,
            stream=self.stream,
            course=course,
            append_logs=self._loops > 0,
            guard=self.guard,
        )
        self._loops += 1
        self._step("vision and control ready", t0)

        def first_setpoint() -> None:
            self.first_setpoint_s = self.clock.now()
            self._step("first setpoint", t0)

        self.loop.on_first_setpoint = first_setpoint
        with self.guard.phase_of(Phase.AVOID, unless=(Phase.ROUTE,)):
            reason = self.loop.run(seconds, until)
        self.last_summary = self.loop.summary(reason)
        return reason

    # ------------------------------------------------------------------ going somewhere
    def fly_to(self, target, **kwargs) -> LegResult:
        """Fly to ``target`` with avoidance (:meth:`Navigator.fly_to`); the
        :class:`LegResult`'s ``end`` names why the leg ended."""
        return self.nav.fly_to(target, **kwargs)

    def fly_route(self, targets, **kwargs) -> list[LegResult]:
        return self.nav.fly_route(targets, **kwargs)

    def return_home(self, **kwargs) -> LegResult:
        return self.nav.return_home(**kwargs)

    def turn_to(self, heading_deg: float, timeout_s: float = 30.0) -> LegResult:
        return self.nav.turn_to(heading_deg, timeout_s)

    def turn_by(self, degrees: float, timeout_s: float = 30.0) -> LegResult:
        return self.nav.turn_by(degrees, timeout_s)

    def hold(self, seconds: float) -> LegResult:
        return self.nav.hold(seconds)

    @property
    def stopped_by_signal(self) -> bool:
        return self._stop

    def land(self, wait: bool = True, timeout_s: float = 60.0) -> None:
        """Land, only while the vehicle is ours (:func:`companion.mission.takeoff.land`)."""
        land(self, wait, timeout_s)

    def close(self, reason: str = "close") -> None:
        """The end of every mission, however it ended: the stop path (zero velocity, then the
        hand-over, while the vehicle is ours), then the link, camera and logs closed."""
        try:
            if self.guard is not None:
                self.guard.stop(self.guard.stop_reason or reason, self.clock)
        finally:
            if self._upkeep is not None:
                self._upkeep.cancel()
            if getattr(self, "stream", None) is not None:
                self.stream.stop()
            if self.camera is not None:
                self.camera.close()
            self.link.close()
            self.telemetry.close()
            self._signals.restore()
            if self.run_dir is not None:
                self.run_dir.finish(self.guard.stop_reason or reason if self.guard else reason)
            self._remove_log_handler()

    def _remove_log_handler(self) -> None:
        remove_log(self._log_handler)
        self._log_handler = None

    def __enter__(self) -> Mission:
        return self

    def __exit__(self, exc_type, exc, _tb) -> None:
        if exc_type is None:
            self.close()
        elif issubclass(exc_type, PilotTookOver):
            self.close("pilot took over")
        else:
            self.close(f"{exc_type.__name__}: {exc}")


__all__ = ["LegResult", "LinkError", "Mission", "MissionError", "MissionEvent"]
__all__ += ["PilotTookOver", "StopRequested"]
