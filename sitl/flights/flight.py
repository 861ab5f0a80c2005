"""A whole SITL flight in lockstep: the companion's own mission and avoidance loop (the
program a board runs) flying the simulated ArduCopter, the JSBSim vehicle and the virtual
camera, on one simulated clock, in one process.

The companion gets nothing a board would not have: real MAVLink 2 bytes both ways over an
in-memory transport (its own link class, sequence numbers, the message rates it asks for,
the autopilot's ``time_boot_ms``), frames through its ``Camera`` interface, time from an
injected clock (:mod:`sitl.flights.lockstep`). The vehicle state it uses comes only from the
telemetry it receives. The harness judges the flight from the truth: collisions, clearance,
the goal. Deterministic for a seed and config.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections import Counter, deque
from collections.abc import Callable
from pathlib import Path

from tqdm import tqdm

from beesight.companion.loop.avoidance import ExitReason, FrameEvent
from beesight.companion.mission import Mission
from beesight.companion.mission.script import MissionScript
from beesight.config.errors import BeesightError
from beesight.control.types import Guard
from beesight.sitl.config import SimulationConfig
from beesight.sitl.flights.lockstep import SimCamera, build_rig
from beesight.sitl.flights.metrics import free_distance_m
from beesight.sitl.flights.monitor import Collision, FlightEnd, Sample
from beesight.sitl.flights.records import (
    FlightResult,
    FlowSnapshot,
    FrameRecord,
    MissionRecord,
    flight_metrics,
)
from beesight.sitl.flights.runner import SitlRunner
from beesight.sitl.flights.truth_log import TruthLog
from beesight.sitl.world.model import World

log = logging.getLogger("beesight.sim")
CENTRING_EVERY = 5  # frames between centring probes (two sphere-traced rays each)
BLOCKED_END_S = 5.0  # blocked (boxed in, both sides re-measured) this long ends the flight
HELD = (Guard.BLOCKED_AHEAD,)

__all__ = ["FlightEnd", "FlightResult", "FrameRecord", "LockstepFlight", "Sample"]


class LockstepFlight:
    """``out``: the run folder for the companion's logs (frames.csv, timing.csv,
    companion.tlog, companion.log, summary.json) and sim.tlog; None keeps everything in
    memory (tests, batches)."""

    def __init__(
        self,
        cfg: SimulationConfig,
        world: World,
        duration_s: float = 40.0,
        takeoff_m: float | None = None,
        out: Path | None = None,
        video_path: Path | None = None,
        progress: bool = False,
        script: MissionScript | None = None,
    ) -> None:
        """``script``: a mission script flown after take-off instead of plain avoidance (its
        legs end the flight, ``duration_s`` bounds it, a collision stops it; the world's
        goal is recorded when reached, and does not stop it)."""
        self.cfg = cfg
        self.script = script
        self.world = world
        self.duration_s = duration_s
        self.takeoff_m = takeoff_m or cfg.control.altitude.target_height_m
        self.out = out
        self.video_path = video_path
        self.progress = progress
        self.on_frame: Callable[[float], None] | None = None  # after each frame (soak)
        self.keep_frames: int | None = None  # keep only the newest N frame records (soak)
        self.runner: SitlRunner | None = None
        self.mission: Mission | None = None
        self.measured_compute_s: float | None = None
        self.charge_s = 0.0
        self.t0_s = 0.0  # the companion's clock when avoidance began (truth's t = 0)
        self._centring: dict[int, float | None] = {}
        self._frames: deque[FrameRecord] = deque()
        self._blocked_since: float | None = None
        self._blocked = False
        self._snapshot: FlowSnapshot | None = None
        self._writer = None
        self._truth_log: TruthLog | None = None
        self._script_deadline_s = math.inf  # a mission script's end (its duration)
        self.home_ned_m = (0.0, 0.0, 0.0)  # the autopilot's local origin in the world
        self._next_progress = 0.0
        self._bar: tqdm | None = None  # the progress bar, once the flight is under way

    @property
    def _loop(self):
        return self.mission.loop if self.mission is not None else None

    @property
    def frame_ms(self) -> list[float]:
        """The companion's vision + control wall time per frame (the newest 10 000)."""
        return list(self._loop.process_ms) if self._loop is not None else []

    @property
    def frame_stages(self):
        """The companion's per-stage wall seconds over its frames (:class:`FrameStages`)."""
        return self._loop.stats.stages if self._loop is not None else None

    # ------------------------------------------------------------------ harness side
    def _on_render(self, camera: SimCamera):
        def sink(image, t_s: float, state) -> None:
            camera.publish(image, t_s)
            if camera._index % CENTRING_EVERY == 0:
                self._centring[camera._index - 1] = self._centring_m(state, t_s)

        return sink

    def _centring_m(self, s, t_s: float) -> float | None:
        """Half the difference of the free distances to the left and right (both seen)."""
        geometry = self.runner.geometry
        c, sn = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
        left = free_distance_m(geometry, s.position_ned_m, (sn, -c), t_s)
        right = free_distance_m(geometry, s.position_ned_m, (-sn, c), t_s)
        if math.isinf(left) or math.isinf(right):
            return None
        return abs(left - right) / 2.0

    def _free_m(self) -> tuple[float, float, float]:
        """Free distance left, right and ahead of the vehicle now (truth)."""
        s = self.runner.vehicle.state
        g, t = self.runner.geometry, self.runner.time_s
        c, sn = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
        left = free_distance_m(g, s.position_ned_m, (sn, -c), t)
        right = free_distance_m(g, s.position_ned_m, (-sn, c), t)
        return left, right, free_distance_m(g, s.position_ned_m, (c, sn), t)

    def _ended(self) -> bool:
        return self.runner.end is not None or self._blocked

    # ------------------------------------------------------------------ companion side
    def _on_frame(self, ev: FrameEvent) -> None:
        """A listener on the companion's loop: what it computed and sent, per frame."""
        t = ev.capture_s - self.t0_s
        sent = ev.setpoint
        was = self._frames[-1].sent if self._frames else None
        starts = (
            sent is not None
            and abs(sent.right_m_s) > 0.3
            and (was is None or abs(was.right_m_s) <= 0.3)
        )
        self._frames.append(
            FrameRecord(
                t,
                ev.region_flow,
                ev.decision,
                self._centring.pop(ev.index, None),
                ev.setpoint,
                ev.reason.value,
                ev.latency_ms,
                ev.process_ms,
                self._free_m() if starts else None,
                ev.frontal,
            )
        )
        self._centring = {k: v for k, v in self._centring.items() if k > ev.index}
        if ev.decision.guard not in HELD:
            self._blocked_since = None
        elif self._blocked_since is None:
            self._blocked_since = ev.capture_s
        elif ev.capture_s - self._blocked_since >= BLOCKED_END_S:
            self._blocked = True
        if self._truth_log is not None:
            runner = self.runner
            self._truth_log.on_frame(ev.capture_s, runner.time_s, runner.vehicle.state)
        loop = self.mission.loop
        rf = ev.region_flow
        if self._snapshot is None and rf is not None and t >= 0.4 * self.duration_s:
            self._snapshot = FlowSnapshot(
                loop.pipeline.last_preprocessed.enhanced.copy(), loop.pipeline.last_field, rf, t
            )
        if self.video_path is not None and rf is not None:
            self._write_video(loop.pipeline, rf)
        if self.on_frame is not None:
            self.on_frame(t)
        if self.progress and t >= self._next_progress:
            self._next_progress += 1.0
            self._progress(t)

    # ------------------------------------------------------------------ the flight
    def run(self) -> FlightResult:
        cfg = self.cfg
        self._frames = deque(maxlen=self.keep_frames)
        rig = build_rig(
            cfg,
            self.world,
            self.out,
            max_samples=None if self.keep_frames is None else 10 * self.keep_frames,
            frame_sink=self._on_render,
        )
        self.runner, clock, link, camera = rig.runner, rig.clock, rig.link, rig.camera
        runner = rig.runner
        self.world = runner.world  # as the seed's conditions placed it
        self.measured_compute_s = rig.measured_compute_s
        self.charge_s = clock.charge_s
        wall0 = time.perf_counter()
        end = FlightEnd.TIMEOUT
        exit_reason = None
        try:
            self.mission = mission = Mission(
                link,
                camera,
                cfg,
                log_dir=self.out,
                print_status=False,
                write_logs=self.out is not None,
                should_stop=self._script_over,
            )
            try:
                mission.engage(self.takeoff_m)
            except BeesightError as exc:
                log.warning("take-off failed: %s", exc)
                return self._finish(FlightEnd.TAKEOFF_FAILED, None, wall0, wall0)
            self.t0_s = clock.now()
            self._next_progress = 0.0
            self.home_ned_m = home = runner.autopilot.home_ned_m
            if mission.telemetry.file is not None:
                sink = mission.telemetry.file
                self._truth_log = TruthLog(sink.context, sink.ns, self.world, home)
            wall_avoid0 = time.perf_counter()
            stage0 = dataclasses.replace(runner.stage_wall_s)
            if self.script is not None:
                return self._fly_script(mission, clock, wall_avoid0, wall0, stage0)
            exit_reason = mission.avoid(
                seconds=self.duration_s, until=self._ended, listeners=(self._on_frame,)
            )
            self.stage_wall_s = runner.stage_wall_s.since(stage0)
            if runner.end is not None:
                end = runner.end
            elif self._blocked:
                end = FlightEnd.BLOCKED
            elif exit_reason.value != "duration":
                end = FlightEnd.COMPANION_ENDED
            result = self._finish(end, exit_reason, wall_avoid0, wall0)
            clock.sleep(0.05)  # deliver the loop's last (stop) setpoints to the autopilot
            return result
        finally:
            if self.mission is not None:
                self.mission.close()
            else:
                link.close()
            runner.close()
            if self._writer is not None:
                self._writer.release()
            if self._bar is not None:
                self._bar.close()

    def _script_over(self) -> bool:
        """A mission script's flight is over: a collision, or its time is up."""
        runner = self.runner
        return runner.end is FlightEnd.COLLISION or runner.time_s >= self._script_deadline_s

    def _fly_script(self, mission: Mission, clock, wall_avoid0: float, wall0: float, stage0):
        runner = self.runner
        runner.stop_at_goal = False  # a mission decides where it ends
        self._script_deadline_s = clock.now() + self.duration_s
        mission.listeners = (self._on_frame,)
        try:
            self.script.run(mission)
        except BeesightError as exc:
            log.warning("mission script %s: %s", self.script.path, exc)
        self.stage_wall_s = runner.stage_wall_s.since(stage0)
        legs = mission.nav.legs
        if runner.end is FlightEnd.COLLISION:
            end = FlightEnd.COLLISION
        elif all(leg.ok for leg in legs) and mission.guard.stop_reason is None:  # none: avoid
            end = FlightEnd.MISSION_COMPLETE
        else:
            end = FlightEnd.MISSION_INCOMPLETE
        result = self._finish(end, ExitReason.CONDITION, wall_avoid0, wall0)
        home = runner.autopilot.home_ned_m
        result.mission = MissionRecord(
            str(self.script.path),
            list(mission.nav.targets),
            list(legs),
            list(mission.events),
            runner.goal_reached_s is not None,
            (home[0], home[1]),
        )
        clock.sleep(0.05)
        return result

    def _finish(self, end: FlightEnd, exit_reason, wall_avoid0: float, wall0: float):
        wall = time.perf_counter() - wall_avoid0
        runner = self.runner
        flown_s = max(0.0, runner.time_s - self.t0_s) if exit_reason is not None else 0.0
        samples = [
            Sample(s.t_s - self.t0_s, s.pos, s.vel, s.yaw, s.clearance_m)
            for s in runner.samples
            if s.t_s >= self.t0_s - 1e-9
        ]
        loop = self.mission.loop if self.mission is not None else None
        companion = loop.summary(exit_reason).as_dict() if loop is not None else {}
        frames = list(self._frames)
        metrics = flight_metrics(
            self.world,
            end,
            samples,
            frames,
            [
                Collision(c.t_s - self.t0_s, c.label, c.position_ned_m)
                for c in runner.collisions
                if c.t_s >= self.t0_s
            ],
            flown_s,
            wall,
            self._start_ne(samples),
            None if self.script is None else runner.goal_reached_s is not None,
        )
        result = FlightResult(metrics, samples, frames, self._snapshot, wall, companion)
        result.companion["compute_latency"] = {
            "mode": self.cfg.sitl.compute_latency,
            "measured_ms": (
                None if self.measured_compute_s is None else round(1e3 * self.measured_compute_s, 3)
            ),
            "charged_ms": round(1e3 * self.charge_s, 3),
        }
        result.companion["failsafe_frames"] = dict(Counter(f.reason for f in frames))
        result.companion["conditions"] = runner.conditions.as_dict()
        result.companion["wall_s_total"] = round(time.perf_counter() - wall0, 3)
        return result

    def _start_ne(self, samples) -> tuple[float, float] | None:
        return (samples[0].pos[0], samples[0].pos[1]) if samples else None

    def _progress(self, t: float) -> None:
        """The simulated seconds so far (tqdm: quiet when stderr is not a terminal)."""
        if self._bar is None:
            self._bar = tqdm(
                total=self.duration_s, unit="s", desc="simulated", disable=None, leave=False
            )
        self._bar.update(min(t, self.duration_s) - self._bar.n)

    def _write_video(self, pipeline, rf) -> None:
        import cv2

        from beesight.vision.draw import draw_flow

        image = pipeline.last_preprocessed.enhanced
        if self._writer is None:
            h, w = self.cfg.camera.height_px, self.cfg.camera.width_px
            self._writer = cv2.VideoWriter(
                str(self.video_path), cv2.VideoWriter_fourcc(*"mp4v"), self.cfg.camera.fps, (w, h)
            )
        overlay = draw_flow(
            image, pipeline.last_field, self.cfg.vision.regions, rf, arrow_scale_s=rf.dt_s * 3
        )
        self._writer.write(
            cv2.resize(overlay, (self.cfg.camera.width_px, self.cfg.camera.height_px))
        )
