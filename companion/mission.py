"""A small mission-scripting API around the companion process.

    from beesight.companion.mission import Mission

    with Mission("udpout:127.0.0.1:14550", camera="http://127.0.0.1:8080/stream.mjpg") as m:
        m.wait_ready()
        m.set_mode("GUIDED")
        m.arm()
        m.takeoff(1.5)
        m.avoid(seconds=20)
        m.land()

Every wait has a timeout and raises :class:`MissionError` saying what did not happen.

``connect`` and ``camera`` are connection strings on a board; the lockstep SITL hands in
its own link (over an in-memory transport) and camera instead, and every wait then passes
simulated time through the link's clock: the same mission code flies in both.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path

from beesight.companion.autopilot_state import Autopilot
from beesight.companion.avoidance import AvoidanceLoop, ExitReason, FrameListener
from beesight.companion.camera import Camera, DeviceRequest, open_camera
from beesight.companion.clock import Clock, MonotonicClock
from beesight.companion.config import BeesightConfig, load_config
from beesight.companion.link import LinkError, MavlinkLink
from beesight.companion.loop_stats import LoopSummary
from beesight.companion.mavlink import mavlink
from beesight.companion.navigation import Callback, Navigator
from beesight.companion.outcomes import LegResult, MissionEvent
from beesight.companion.stream import SetpointStream
from beesight.config.errors import BeesightError
from beesight.control.types import VelocitySetpoint

log = logging.getLogger("beesight.mission")


OFFBOARD_PRESTREAM_S = 1.5  # PX4 wants > 1 s of stream before OFFBOARD (20 Hz x 1.5 s works)
PX4_CLIMB_MIN_M_S = 0.3
PX4_CLIMB_MAX_M_S = 1.0


class MissionError(BeesightError):
    """A mission step did not complete."""


class _ClockFormatter(logging.Formatter):
    """Log lines stamped by the mission's clock (Unix time on a board; in the lockstep SITL
    the simulated time, on the same epoch as its .tlog files)."""

    def __init__(self, clock: Callable[[], Clock | None]) -> None:
        super().__init__("%(asctime)s %(levelname)s %(name)s: %(message)s")
        self._clock = clock

    def formatTime(self, record, datefmt=None):  # noqa: N802 - logging's name
        clock = self._clock()
        t = clock.unix_s() if clock is not None else record.created
        # logging's own layout (local time, comma before the milliseconds)
        return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(t)) + f",{int(t * 1e3) % 1000:03d}"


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
    ) -> None:
        """``on_event``: called with each :class:`MissionEvent` (engaged, held, blocked,
        arrived, pilot took over, ...) as it happens; all are kept in ``events``."""
        self.cfg = config if isinstance(config, BeesightConfig) else load_config(config)
        self.events: list[MissionEvent] = []
        self.on_event = on_event
        # the harness's "the flight is over" (a collision in the SITL); None on a board
        self.should_stop: Callable[[], bool] | None = None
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
        if write_logs:
            self.log_dir = log_dir or Path(self.cfg.companion.log_dir) / time.strftime(
                "fly-%Y%m%d-%H%M%S"
            )
            self.log_dir.mkdir(parents=True, exist_ok=True)
            self._setup_logging()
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
            t0 = self.clock.now()
            self.link.wait_heartbeat()
            self._step("autopilot heartbeat", t0)
            t0 = self.clock.now()
            self.link.request_streams(confirm=True)
            self._step("telemetry streams requested", t0)
            # our heartbeat and the streams' upkeep from a timer, through every wait
            self._upkeep = self.clock.every(0.5, self._keep_link)
            # setpoints stream for as long as the mission lives (PX4: zero velocity whenever
            # nothing is commanded), whatever the mission is doing or waiting for
            self.stream = SetpointStream(self.link, self.cfg.companion.setpoint_rate_hz, self.clock)
            self.stream.start()
        except BaseException:
            if self._upkeep is not None:
                self._upkeep.cancel()
            self._remove_log_handler()
            raise
        self.camera_source = camera if isinstance(camera, str) or camera is None else None
        self.camera: Camera | None = None if isinstance(camera, str) else camera
        self.print_status = print_status
        self.loop: AvoidanceLoop | None = None
        self._stop = False
        self.last_summary: LoopSummary | None = None

    def _step(self, name: str, t0: float) -> None:
        seconds = self.clock.now() - t0
        self.startup.append((name, seconds))
        log.info("start-up: %s in %.3f s", name, seconds)

    def _keep_link(self) -> None:
        self.link.heartbeat()
        self.link.maintain_streams()
        self.link.persist_signing()

    def _setup_logging(self) -> None:
        handler = logging.FileHandler(self.log_dir / "companion.log", mode="w")
        handler.setFormatter(_ClockFormatter(lambda: self.clock))
        root = logging.getLogger("beesight")
        root.addHandler(handler)
        root.setLevel(logging.INFO)
        self._log_handler = handler

    @property
    def state(self):
        return self.link.state

    def _wait(
        self,
        what: str,
        cond: Callable[[], bool],
        timeout_s: float,
        raise_on_timeout: bool = True,
        every: Callable[[], None] | None = None,
    ) -> None:
        """Until ``cond()``, polling the link; ``every()`` runs on each pass."""
        deadline = self.clock.now() + timeout_s
        while self.clock.now() < deadline:
            self.link.heartbeat()
            self.link.poll(block_s=0.05)
            if every is not None:
                every()
            if cond():
                return
        if raise_on_timeout:
            raise MissionError(f"{what}: not within {timeout_s:g} s")

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """Until the autopilot reports a position estimate (LOCAL_POSITION_NED)."""
        self._wait("autopilot ready (position estimate)", self.link.position_ok, timeout_s)

    @property
    def is_px4(self) -> bool:
        return self.state.kind is Autopilot.PX4

    def set_mode(self, name: str, timeout_s: float = 5.0) -> None:
        if name == "OFFBOARD" and self.is_px4:
            self._await_offboard_signal()
        result = self.link.set_mode(name)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise MissionError(f"set mode {name}: refused (MAV_RESULT {result})")
        self.link.request_heartbeat()
        self._wait(f"mode {name}", lambda: self.state.mode == name, timeout_s)

    def _await_offboard_signal(self) -> None:
        """PX4 enters OFFBOARD only once setpoints have streamed (> 2 Hz) for more than a
        second (docs: flight_modes/offboard); the mission's stream has run since it began,
        so this waits only right after start-up."""
        remaining = OFFBOARD_PRESTREAM_S - self.stream.streaming_s
        if remaining > 0:
            self._wait("setpoint stream", lambda: False, remaining, raise_on_timeout=False)

    def arm(self, timeout_s: float = 10.0) -> None:
        deadline = self.clock.now() + timeout_s
        while True:
            result = self.link.command_ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            if result == mavlink.MAV_RESULT_ACCEPTED:
                break
            if self.clock.now() > deadline:
                raise MissionError(
                    f"arm: refused (MAV_RESULT {result}); last messages: "
                    f"{self.state.statustexts[-3:]}"
                )
            self.clock.sleep(0.5)
        self.link.request_heartbeat()
        self._wait("armed", lambda: self.state.armed, 5.0)
        self.nav.home_ne_m = self.nav.ne_m()

    def takeoff(self, height_m: float, timeout_s: float = 30.0) -> None:
        """ArduPilot: MAV_CMD_NAV_TAKEOFF in GUIDED. PX4: NAV_TAKEOFF would switch to
        AUTO.TAKEOFF and then AUTO.LOITER, out of OFFBOARD; instead the mission climbs with
        OFFBOARD velocity setpoints from the arming point (up at 0.3-1 m/s, slowing into
        the target height) and then holds there at zero velocity."""
        if self.is_px4:
            return self._px4_climb(height_m, timeout_s)
        result = self.link.command_ack(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, height_m)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise MissionError(f"takeoff: refused (MAV_RESULT {result})")
        self._wait(
            f"takeoff to {height_m:g} m",
            lambda: (self.state.height_m or 0.0) >= height_m - 0.15,
            timeout_s,
        )

    def _px4_climb(self, height_m: float, timeout_s: float) -> None:
        if self.state.mode != "OFFBOARD" or not self.state.armed:
            raise MissionError(
                f"takeoff on PX4 climbs in OFFBOARD: arm and set OFFBOARD first "
                f"(mode {self.state.mode}, {'armed' if self.state.armed else 'disarmed'})"
            )

        def climb() -> None:
            error_m = height_m - (self.state.height_m or 0.0)
            up = min(PX4_CLIMB_MAX_M_S, max(PX4_CLIMB_MIN_M_S, 0.8 * error_m))
            self.stream.set(VelocitySetpoint(0.0, 0.0, -up, 0.0, self.clock.now()))

        try:
            self._wait(
                f"takeoff to {height_m:g} m",
                lambda: (self.state.height_m or 0.0) >= height_m - 0.15,
                timeout_s,
                every=climb,
            )
        finally:
            self.stream.set(None)  # hold: zero velocity in OFFBOARD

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
        the configured control stage; ``course``: a leg's line (see :meth:`fly_to`)."""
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
            listeners=(*self.listeners, *listeners),
            controller=controller,
            stream=self.stream,
            course=course,
            append_logs=self._loops > 0,
        )
        self._loops += 1
        self._step("vision and control ready", t0)

        def first_setpoint() -> None:
            self.first_setpoint_s = self.clock.now()
            self._step("first setpoint", t0)

        self.loop.on_first_setpoint = first_setpoint
        if threading.current_thread() is not threading.main_thread():
            reason = self.loop.run(seconds, until)  # signals reach the main thread only
            self.last_summary = self.loop.summary(reason)
            return reason
        previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

        def on_signal(signum, _frame):
            log.warning("signal %d: stopping", signum)
            self.loop.stop_requested = True
            self._stop = True

        for s in previous:
            signal.signal(s, on_signal)
        try:
            reason = self.loop.run(seconds, until)
        finally:
            for s, h in previous.items():
                signal.signal(s, h)
        self.last_summary = self.loop.summary(reason)
        return reason

    # ------------------------------------------------------------------ going somewhere
    def fly_to(self, target, **kwargs) -> LegResult:
        """Fly to ``target`` with avoidance; see :meth:`Navigator.fly_to` and
        :mod:`companion.navigation`. Returns a :class:`LegResult` whose ``end`` names why
        the leg ended (arrived, blocked, timeout, pilot took over, link or camera lost)."""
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
        """ArduPilot: MAV_CMD_NAV_LAND. PX4: AUTO.LAND (DO_SET_MODE 4/6)."""
        if self.is_px4:
            self.stream.set(None)
            self.set_mode("LAND")
            if wait:
                self._wait("landed and disarmed", lambda: not self.state.armed, timeout_s)
            return
        result = self.link.command_ack(mavlink.MAV_CMD_NAV_LAND)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise MissionError(f"land: refused (MAV_RESULT {result})")
        if wait:
            self._wait("landed and disarmed", lambda: not self.state.armed, timeout_s)

    def close(self) -> None:
        if self._upkeep is not None:
            self._upkeep.cancel()
        if getattr(self, "stream", None) is not None:
            self.stream.stop()
        if self.camera is not None:
            self.camera.close()
        self.link.close()
        self._remove_log_handler()

    def _remove_log_handler(self) -> None:
        if self._log_handler is not None:
            logging.getLogger("beesight").removeHandler(self._log_handler)
            self._log_handler.close()
            self._log_handler = None

    def __enter__(self) -> Mission:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["LegResult", "LinkError", "Mission", "MissionError", "MissionEvent"]
