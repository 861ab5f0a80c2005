"""The companion's control loop: camera -> vision -> fuzzy control -> MAVLink setpoints.

Setpoints stream at a fixed rate (``[companion] setpoint_rate_hz``) whether frames come or
not; a new frame's command goes out as soon as it is computed (low latency), and the
periodic stream resumes from there. Every tick the failsafe rules decide whether we command,
hold, hand over or stay silent; every change of reason is logged by name. Commands go out
only while the vehicle is armed and in GUIDED/OFFBOARD.
"""

from __future__ import annotations

import contextlib
import enum
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from beesight.companion.autopilot_state import Autopilot, AutopilotState
from beesight.companion.camera import Camera
from beesight.companion.clock import Clock, MonotonicClock
from beesight.companion.config import BeesightConfig
from beesight.companion.failsafe import Action, Assessment, Engagement, Inputs, Reason, assess
from beesight.companion.flight_log import (
    TIMING_COLUMNS,
    FrameLog,
    VideoRecorder,
    frame_row,
)
from beesight.companion.link import MavlinkLink
from beesight.companion.loop_stats import LoopStats, LoopSummary
from beesight.companion.stream import SetpointStream
from beesight.config.errors import BeesightError, FrameSizeChangedError
from beesight.control.controller import AvoidanceController, build_evaluator
from beesight.control.types import ControlDecision, Course, VelocitySetpoint
from beesight.vision.pipeline import VisionPipeline
from beesight.vision.translation import CameraVelocity
from beesight.vision.types import Frame, RegionFlow

BURST_FRACTION = 0.5
"""Frames closer together than this share of the camera's frame period come in a burst."""
log = logging.getLogger("beesight.companion")


class ExitReason(enum.Enum):
    DURATION = "duration"
    CONDITION = "condition"
    SIGNAL = "signal"
    CAMERA_LOST = "camera_lost"
    LANDED = "landed"


@dataclass(frozen=True)
class FrameEvent:
    """One processed frame as the loop saw it, for listeners (logs, the SITL's report).
    ``setpoint`` is what went out for it (None: nothing was sent); ``sent_s`` and
    ``capture_s`` are on the loop's clock."""

    index: int
    capture_s: float
    sent_s: float
    region_flow: RegionFlow | None
    decision: ControlDecision
    setpoint: VelocitySetpoint | None
    reason: Reason
    mode: str
    latency_ms: float | None
    process_ms: float


FrameListener = Callable[[FrameEvent], None]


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
    ) -> None:
        """``controller``: the control stage (default: the configured fuzzy controller);
        anything with ``step(region_flow, t_s, height_m) -> ControlDecision`` and
        ``reset()``, e.g. a mission's own wrapper around it. ``stream``: the setpoint stream
        (a mission's, which runs for as long as the companion does; default: the loop's own,
        for the time it runs). ``course``: a mission leg's line, read from the autopilot's
        state each frame and handed to the controller (``step(..., course=)``), which pulls
        the vehicle back to it when the way is clear and slows into the target.
        ``append_logs``: add to the run folder's frames.csv and timing.csv (a mission's
        later legs) instead of starting them."""
        self.cfg = cfg
        self.link = link
        self.camera = camera
        self.clock = clock or link.clock or MonotonicClock()
        self.print_status = print_status
        self.pipeline = VisionPipeline(cfg.vision, cfg.camera.model())
        self.controller = controller or AvoidanceController(
            cfg.control, build_evaluator(cfg.control)
        )
        self.engagement = Engagement(cfg.companion.failsafe.reengage)
        self.on_first_setpoint: Callable[[], None] | None = None  # once, at the first command
        self._owns_stream = stream is None
        self.stream = stream or SetpointStream(link, cfg.companion.setpoint_rate_hz, self.clock)
        self._stream_sent0 = self.stream.sent
        self.listeners = list(listeners)
        self.course = course
        self.frame_log = FrameLog(log_dir / "frames.csv", append=append_logs) if log_dir else None
        self.timing_log = (
            FrameLog(log_dir / "timing.csv", TIMING_COLUMNS, append=append_logs)
            if log_dir
            else None
        )
        self._prev_frame_boot_s: float | None = None  # autopilot time of the previous frame
        self.log_dir = log_dir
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
        """The interval this frame's flow measures in the autopilot's boot time: from the
        previous frame the pipeline took to this one, so the ATTITUDE and LOCAL_POSITION_NED
        messages that count are those stamped in it (not those that happened to arrive since
        the last frame). (None, None) before the boot clock is known."""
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
        st = self.link.state
        burst = frame.timestamp_s - self.last_capture_s < BURST_FRACTION / self.cfg.camera.fps
        if burst:
            # frames in a burst (a stream's buffer draining): a stream stamps frames as they
            # arrive, so the one before was older than its time says and the flow between
            # them would read many times too fast (near): start the flow again from this one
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
        self.last_capture_s = frame.timestamp_s
        if burst and rf is None and self.decision is not None:
            self.last_flow = None  # logged as no flow; the last decision stands until the next
            return
        self.last_flow = rf
        if self.course is None:
            self.decision = self.controller.step(rf, frame.timestamp_s, st.height_m)
        else:
            course = self.course(st)
            self.decision = self.controller.step(rf, frame.timestamp_s, st.height_m, course=course)
        self.seen_frame = True
        self.stats.frames += 1
        compute_s = time.perf_counter() - wall0
        self.stats.process_ms.append(1e3 * compute_s)
        self.clock.spent(compute_s)  # a simulated clock charges it (or a set latency)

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

    def _tick(self, new_frame) -> None:
        link = self.link
        link.poll()
        link.heartbeat()
        st = link.state
        was_engaged = self.engagement.was_engaged
        if self.engagement.update(st.armed, st.engaged_mode):
            log.warning("pilot took over: mode %s; commands stopped", st.mode)
            link.statustext(f"stopped: pilot set {st.mode}")
        if self.engagement.was_engaged and not was_engaged:
            # a new engagement starts from rest and forgets what was ahead (a frontal hold)
            self.controller.reset()
        now = self.clock.now()
        camera_action = self._camera_lost_action()
        a = assess(
            self._inputs(now),
            self.cfg.companion.failsafe,
            self.cfg.companion.link.heartbeat_timeout_s,
            self.engagement.locked_out,
            self.camera_action_done,
            hold_on_camera_lost=camera_action == "HOLD",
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
            self._hand_over(camera_action)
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

    def _hand_over(self, mode: str) -> None:
        """Ask for the camera-lost mode and make sure of it: COMMAND_ACK awaited and the
        command resent on a lossy link (5 tries in 5 s, the stream going on meanwhile), the
        outcome logged either way."""
        try:
            result = self.link.set_mode(mode, wait=True)
        except BeesightError as exc:  # no ACK at all, or the mode is unknown here
            log.error("camera lost: %s not confirmed: %s", mode, exc)
            return
        if result == 0:
            log.warning("camera lost: %s accepted", mode)
        else:
            log.error("camera lost: %s refused (MAV_RESULT %s)", mode, result)

    def _camera_lost_action(self) -> str:
        """The configured camera-lost action for the autopilot on the link."""
        fs = self.cfg.companion.failsafe
        if self.link.state.kind is Autopilot.PX4:
            return fs.camera_lost_action_px4
        return fs.camera_lost_action_ardupilot

    @property
    def setpoints_sent(self) -> int:
        """Setpoints the stream sent while this loop ran."""
        return self.stream.sent - self._stream_sent0

    def _try_statustext(self, text: str) -> None:
        with contextlib.suppress(OSError):
            self.link.statustext(text)

    def _publish(self, frame: Frame, sp: VelocitySetpoint | None, latency_ms) -> None:
        event = FrameEvent(
            index=frame.index,
            capture_s=frame.timestamp_s,
            sent_s=self.clock.now(),
            region_flow=self.last_flow,
            decision=self.decision,
            setpoint=sp,
            reason=self.assessment.reason,
            mode=self.link.state.mode,
            latency_ms=latency_ms,
            process_ms=self.stats.process_ms[-1] if self.stats.process_ms else 0.0,
        )
        if self.frame_log is not None:
            self.frame_log.row(frame_row(event))
        if self.timing_log is not None:
            self.timing_log.row({"frame": event.index, "process_ms": event.process_ms})
        for listener in self.listeners:
            listener(event)

    # -------------------------------------------------------------- run
    def run(
        self, duration_s: float | None = None, until: Callable[[], bool] | None = None
    ) -> ExitReason:
        period = 1.0 / self.cfg.companion.setpoint_rate_hz
        self.stats.cpu0_s = time.process_time()
        self._stream_sent0 = self.stream.sent
        self.stream.start()  # (already streaming when a mission owns it)
        start = self.clock.now()
        next_send = start
        next_status = start
        reason = None
        while reason is None:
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
                reason = ExitReason.SIGNAL
            elif duration_s is not None and now - start >= duration_s:
                reason = ExitReason.DURATION
            elif until is not None and until():
                reason = ExitReason.CONDITION
            elif self.camera_action_done:
                reason = ExitReason.CAMERA_LOST
        self._stop(reason)
        return reason

    def _stop(self, reason: ExitReason) -> None:
        st = self.link.state
        if st.armed and st.engaged_mode and not self.engagement.locked_out:
            for _ in range(3):
                self.stream.set(VelocitySetpoint.stop(self.clock.now()), send_now=True)
        self.stream.set(None)  # PX4: zero velocity streams on; ArduPilot: silence
        if self._owns_stream:
            self.stream.stop()
        log.info("avoidance ended: %s", reason.value)
        self._write_summary(reason)
        for frame_log in (self.frame_log, self.timing_log):
            if frame_log is not None:
                frame_log.close()
        if self.recorder is not None:
            self.recorder.close()

    def summary(self, reason: ExitReason | None = None) -> LoopSummary:
        return self.stats.summary(
            reason.value if reason else None, self.setpoints_sent, self.link.figures()
        )

    def _write_summary(self, reason: ExitReason) -> None:
        if self.log_dir is not None:
            self.summary(reason).write(self.log_dir / "summary.json")

    def _status(self) -> None:
        self.stats.sample_memory()
        if not self.print_status:
            return
        sp = self.decision.setpoint if self.decision else None
        line = self.stats.status_line(self.link.state, self.assessment.reason.value, sp)
        print(line, flush=True)
