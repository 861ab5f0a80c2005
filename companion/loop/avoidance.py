"""The companion's control loop: camera -> vision -> fuzzy control -> MAVLink setpoints.

A new frame's command goes out as soon as it is computed; the stream fills the periods
between. Every tick the failsafe rules decide whether we command, hold, hand over or stay
silent (each change logged by name); commands go out only while the guard says the vehicle
is ours."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from beesight.companion.clock import Clock, MonotonicClock
from beesight.companion.config import BeesightConfig
from beesight.companion.loop.camera import Camera
from beesight.companion.loop.events import ExitReason, FrameEvent, FrameListener
from beesight.companion.loop.failsafe import Action, Assessment, Inputs, Reason, assess
from beesight.companion.loop.flight_log import VideoRecorder
from beesight.companion.loop.frame_timing import FrameTiming, FrozenDetector
from beesight.companion.loop.guard import StopRequested, VehicleGuard, limits_from
from beesight.companion.loop.run_logs import RunLogs
from beesight.companion.loop.stats import LoopStats, LoopSummary
from beesight.companion.loop.stream import SetpointStream
from beesight.companion.mavlink.autopilot_state import AutopilotState
from beesight.companion.mavlink.link import MavlinkLink
from beesight.companion.mavlink.modes import Autopilot
from beesight.config.errors import BeesightError, FrameSizeChangedError
from beesight.control.controller import AvoidanceController, build_evaluator
from beesight.control.types import ControlDecision, Course, Pose, VelocitySetpoint
from beesight.vision.pipeline import VisionPipeline
from beesight.vision.translation import CameraVelocity
from beesight.vision.types import Frame

log = logging.getLogger("beesight.companion")


class AvoidanceLoop:
    """The one frame -> setpoint loop: a board runs it with a real clock, an OpenCV camera and
    a socket or serial link; the lockstep SITL runs it unchanged with a simulated clock, its
    virtual camera and an in-memory link."""

    def __init__(
        self,
        cfg: BeesightConfig,
        link: MavlinkLink,
        camera: Camera,
        log_dir: Path | None = None,
        clock: Clock | None = None,
        print_status: bool = True,
        record_path: Path | None = None,
        listeners: tuple[FrameListener, ...] = (),
        controller: AvoidanceController | None = None,
        stream: SetpointStream | None = None,
        course: Callable[[AutopilotState], Course] | None = None,
        append_logs: bool = False,
        guard: VehicleGuard | None = None,
    ) -> None:
        """``controller``: the control stage (default: the configured fuzzy controller).
        ``stream`` and ``guard``: a mission's (default: the loop's own). ``course``: a leg's
        line, from the autopilot's state each frame. ``append_logs``: a mission's later legs
        add to the run folder's logs."""
        self.cfg = cfg
        self.link = link
        self.camera = camera
        self.clock = clock or link.clock or MonotonicClock()
        self.print_status = print_status
        self.pipeline = VisionPipeline(cfg.vision, cfg.camera.model())
        self.controller = controller or AvoidanceController(
            cfg.control, build_evaluator(cfg.control)
        )
        fs = cfg.companion.failsafe
        self.guard = guard or VehicleGuard(link, fs, limits_from(cfg))
        self.on_first_setpoint: Callable[[], None] | None = None  # at the first command
        self._owns_stream = stream is None
        self.stream = stream or SetpointStream(
            link, cfg.companion.setpoint_rate_hz, self.clock, self.guard
        )
        self.guard.stream = self.guard.stream or self.stream
        self.timing = FrameTiming(cfg.camera.fps, fs.stale_frame_ms)
        self.frozen = FrozenDetector(fs.frozen_camera_s)
        self._was_ours = False
        self._announced_takeover = False
        self._stream_sent0 = self.stream.sent
        self.listeners = list(listeners)
        self.course = course
        frontal = getattr(self.controller, "frontal", None)
        self.logs = RunLogs(log_dir, frontal, append_logs) if log_dir is not None else None
        self._prev_frame_boot_s: float | None = None  # autopilot time of the previous frame
        self.decision: ControlDecision | None = None
        self.last_flow = None
        self.assessment = Assessment(Reason.NO_FRAME_YET, Action.SILENT)
        self.last_capture_s = -math.inf
        self.seen_frame = False
        self.camera_action_done = False
        self.stats = LoopStats()
        self.stop_requested = False
        self.recorder = VideoRecorder(record_path, cfg.camera.fps) if record_path else None

    # -------------------------------------------------------------- per frame
    def _frame_interval(self, frame: Frame) -> tuple[float | None, float | None]:
        """The interval this frame's flow measures, in the autopilot's boot time (from the
        previous frame taken), so the telemetry stamped in it counts; (None, None) before the
        boot clock is known."""
        t1 = self.link.to_boot_s(frame.timestamp_s)
        if t1 is None:
            return None, None
        t0 = self._prev_frame_boot_s
        if t0 is None:
            t0 = t1 - 1.0 / self.cfg.camera.fps
        return t0, t1

    def _process(self, frame: Frame) -> None:
        wall0 = time.perf_counter()
        if self.recorder is not None:
            self.recorder.write(frame.image)
        self.link.poll()  # the telemetry of the frame interval first, then the rates over it
        wall1 = self.stats.stages.lap("link_s", wall0)
        st = self.link.state
        kind = self.timing.classify(frame.timestamp_s)
        if kind == "skip":
            self.stats.skipped_frames += 1
            return
        burst = kind == "burst"
        if burst:
            # a buffer draining: its flow would read many times too fast; start from this one
            self.stats.burst_frames += 1
            self.pipeline.reset()
            self._prev_frame_boot_s = None
        try:
            # the mean rates and velocity over the interval the frame's flow measures
            t0, t1 = self._frame_interval(frame)
            rates = st.rates if t1 is None else st.mean_rates(t0, t1)
            ok = self.link.position_ok()
            velocity = CameraVelocity(*st.body_velocity_m_s(t0, t1)) if ok else None
            rf = self.pipeline.process(frame, rates, velocity)
        except BeesightError as exc:
            self.stats.bad_frames += 1
            log.warning("bad frame %d dropped: %s", frame.index, exc)
            if isinstance(exc, FrameSizeChangedError):
                self.pipeline.reset()
                self._prev_frame_boot_s = None
            return
        self._prev_frame_boot_s = self.link.to_boot_s(frame.timestamp_s)
        if self._frozen(frame, st):
            return
        wall2 = self.stats.stages.lap("vision_s", wall1)
        self.last_capture_s = frame.timestamp_s
        if burst and rf is None and self.decision is not None:
            self.last_flow = None  # logged as no flow; the last decision stands until the next
            return
        self.last_flow = rf
        pose = Pose(*st.position_ned_m[:2], st.yaw_rad) if ok else None
        course = None if self.course is None else self.course(st)
        self.decision = self.controller.step(
            rf, frame.timestamp_s, st.height_m, course=course, pose=pose
        )
        self.seen_frame = True
        self.stats.frames += 1
        compute_s = self.stats.stages.lap("control_s", wall2) - wall0
        self.stats.process_ms.append(1e3 * compute_s)
        self.clock.spent(compute_s)  # a simulated clock charges it (or a set latency)

    def _frozen(self, frame: Frame, st) -> bool:
        """Unchanged while moving: none of the stretch's frames was fresh (stale at once)."""
        speed = math.hypot(*st.velocity_ned_m_s[:2]) if self.link.position_ok() else None
        was = self.frozen.frozen
        gray = self.pipeline.last_preprocessed.gray
        if not self.frozen.update(gray, frame.timestamp_s, speed):
            return False
        self.stats.frozen_frames += 1
        self.last_capture_s = min(self.last_capture_s, self.frozen.since_s)
        if not was:
            log.error("camera frozen: the image is unchanged while moving at %.2f m/s", speed)
            self._try_statustext("camera frozen")
        return True

    # -------------------------------------------------------------- per tick
    def _inputs(self, now: float) -> Inputs:
        st = self.link.state
        return Inputs(
            heartbeat_age_s=self.link.heartbeat_age_s(),
            armed=st.armed,
            engaged_mode=st.engaged_mode,
            frame_age_s=now - self.last_capture_s,
            camera_alive=self.camera.alive,
            seen_frame=self.seen_frame,
        )

    def _failsafe_cfg(self):
        """``[companion.failsafe]`` with the stale limit the source's measured rate sets."""
        fs = self.cfg.companion.failsafe
        stale_ms = 1000.0 * self.timing.stale_limit_s
        return fs if stale_ms <= fs.stale_frame_ms else replace(fs, stale_frame_ms=stale_ms)

    def _tick(self, new_frame) -> None:
        link = self.link
        link.poll()
        link.heartbeat()
        st = link.state
        g = self.guard
        if g.took_over and not self._announced_takeover:
            self._announced_takeover = True
            log.warning("pilot took over: mode %s; commands stopped", st.mode)
            self._try_statustext(f"stopped: pilot set {st.mode}")
        ours = g.ours()
        if ours and not self._was_ours:
            # a new engagement starts from rest and forgets what was ahead (a frontal hold)
            self.controller.reset()
        self._was_ours = ours
        now = self.clock.now()
        camera_action = self._camera_lost_action()
        a = assess(
            self._inputs(now),
            self._failsafe_cfg(),
            self.cfg.companion.link.heartbeat_timeout_s,
            g.took_over,
            self.camera_action_done,
            hold_on_camera_lost=camera_action == "HOLD",
            engaged=g.engaged,
            handed_over=g.handed_over,
        )
        changed = a.reason is not self.assessment.reason
        if changed:
            level = logging.INFO if a.reason is Reason.ENGAGED else logging.WARNING
            log.log(
                level,
                "state %s -> %s (%s)",
                self.assessment.reason.value,
                a.reason.value,
                a.action.value,
            )
            if self.logs is not None:
                self.logs.states.change(now, self.assessment, a)
            if a.reason in (
                Reason.CAMERA_LOST,
                Reason.STALE_FRAME,
                Reason.LINK_LOST,
                Reason.LINK_DEGRADED,
            ):
                self._try_statustext(a.reason.value)
        self.assessment = a
        sp = None
        if a.action is Action.SEND_SETPOINT and self.decision is not None:
            sp = self.decision.setpoint
        elif a.action in (Action.SEND_STOP, Action.SEND_SETPOINT):
            sp = VelocitySetpoint.stop(now)
        elif a.action is Action.SWITCH_MODE:
            log.error(
                "camera lost (%s): switching to %s",
                self.camera.reason or "no frames",
                camera_action,
            )
            self.stream.set(VelocitySetpoint.stop(now), send_now=True)
            self.guard.hand_over_now(camera_action, "camera lost")
            self.camera_action_done = True
        latency_ms = None
        # the loop sends its own command each period and at each new frame, after polling the
        # link and assessing the failsafes; the stream's timer fills gaps only
        self.stream.set(sp, send_now=sp is not None)
        if sp is not None and new_frame is not None:
            latency_ms = 1e3 * (self.clock.now() - new_frame.timestamp_s)
            self.stats.latencies_ms.append(latency_ms)
            if self.on_first_setpoint is not None and a.action is Action.SEND_SETPOINT:
                self.on_first_setpoint()
                self.on_first_setpoint = None
        if (
            new_frame is not None
            and self.decision is not None
            and new_frame.timestamp_s == (self.last_capture_s)
        ):
            self._publish(new_frame, sp, latency_ms)

    def _camera_lost_action(self) -> str:
        fs, px4 = self.cfg.companion.failsafe, self.link.state.kind is Autopilot.PX4
        return fs.camera_lost_action_px4 if px4 else fs.camera_lost_action_ardupilot

    @property
    def setpoints_sent(self) -> int:  # while this loop ran
        return self.stream.sent - self._stream_sent0

    def _try_statustext(self, text: str) -> None:
        self.guard._try_statustext(text)

    def _publish(self, frame: Frame, sp: VelocitySetpoint | None, latency_ms) -> None:
        wall0 = time.perf_counter()
        st, fix, pre = self.link.state, self.link.position_ok(), self.pipeline.last_preprocessed
        event = FrameEvent(
            index=frame.index,
            capture_s=frame.timestamp_s,
            sent_s=self.clock.now(),
            region_flow=self.last_flow,
            decision=self.decision,
            setpoint=sp,
            reason=self.assessment.reason,
            mode=st.mode,
            latency_ms=latency_ms,
            process_ms=self.stats.process_ms[-1] if self.stats.process_ms else 0.0,
            gray=None if pre is None else pre.enhanced,
            field=self.pipeline.last_field,
            position_ned_m=tuple(st.position_ned_m) if fix else None,
            velocity_ned_m_s=tuple(st.velocity_ned_m_s) if fix else None,
            yaw_rad=st.yaw_rad,
            phase=f.phase.value if (f := getattr(self.controller, "frontal", None)) else "",
            frontal=f.evidence() if f else None,
        )
        if self.logs is not None:
            self.logs.frame(event)
        for listener in self.listeners:
            listener(event)
        self.stats.stages.lap("logs_s", wall0)

    # -------------------------------------------------------------- run
    def run(
        self, duration_s: float | None = None, until: Callable[[], bool] | None = None
    ) -> ExitReason:
        """Frames -> setpoints until the duration, ``until()``, a stop request (a signal), the
        pilot's takeover or the camera-lost hand-over; whatever ends it (an exception too),
        the loop's logs are closed and the command left at zero velocity."""
        self.stats.cpu0_s = time.process_time()
        self._stream_sent0 = self.stream.sent
        self.stream.start()  # (already streaming when a mission owns it)
        reason = ExitReason.EXCEPTION
        try:
            reason = self._run(duration_s, until)
        except StopRequested:
            reason = ExitReason.SIGNAL
        finally:
            self._stop(reason)
        return reason

    def _run(self, duration_s, until) -> ExitReason:
        period = 1.0 / self.cfg.companion.setpoint_rate_hz
        start = self.clock.now()
        next_send = start
        next_status = start
        while True:
            self.guard.check()
            now = self.clock.now()
            self.camera.wait(max(0.0, min(next_send - now, 0.02)))
            frame = self.camera.latest()
            if frame is not None:
                self._process(frame)
            now = self.clock.now()
            if frame is not None or now >= next_send:
                self._tick(frame)
                next_send = now + period
            if now >= next_status:
                next_status = now + self.cfg.companion.status_interval_s
                self._status()
            if self.stop_requested:
                return ExitReason.SIGNAL
            if self.guard.took_over:
                return ExitReason.PILOT_TOOK_OVER
            if duration_s is not None and now - start >= duration_s:
                return ExitReason.DURATION
            if until is not None and until():
                return ExitReason.CONDITION
            if self.camera_action_done:
                return ExitReason.CAMERA_LOST

    def _stop(self, reason: ExitReason) -> None:
        """The loop's end: zero velocity at once while the vehicle is ours (the stream goes
        on sending it); a loop that owns its stream runs the stop path too."""
        try:
            if self.guard.ours():
                self.stream.set(VelocitySetpoint.stop(self.clock.now()), send_now=True)
            self.stream.set(None)
            if self._owns_stream:
                self.guard.stop(f"avoidance ended: {reason.value}", self.clock)
                self.stream.stop()
        finally:
            log.info("avoidance ended: %s", reason.value)
            if self.logs is not None:
                self.logs.close(replace(self.summary(reason), stop=self.guard.stop_reason))
            if self.recorder is not None:
                self.recorder.close()

    def summary(self, reason: ExitReason | None = None) -> LoopSummary:
        return self.stats.summary(
            reason.value if reason else None, self.setpoints_sent, self.link.figures()
        )

    def _status(self) -> None:
        self.stats.sample_memory()
        if not self.print_status:
            return
        sp = self.decision.setpoint if self.decision else None
        line = self.stats.status_line(self.link.state, self.assessment.reason.value, sp)
        print(line, flush=True)
