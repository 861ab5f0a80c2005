"""A whole SITL flight in lockstep: simulated ArduCopter, JSBSim vehicle, virtual camera and
the companion's vision and control, in one process on one simulation clock.

The companion's commands reach the autopilot as encoded MAVLink messages (the same
SET_POSITION_TARGET_LOCAL_NED the companion process sends), and body rates come from the
vehicle's state as ATTITUDE would give them. Deterministic for a seed.
"""

from __future__ import annotations

import csv
import enum
import json
import logging
import math
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from companion.flight_log import (
    DECISION_COLUMNS,
    FLOW_COLUMNS,
    cells,
    decision_columns,
    flow_columns,
)
from companion.mavlink import mavlink
from companion.tlog import TlogWriter
from control.controller import AvoidanceController, build_evaluator
from control.types import ControlDecision, Guard
from sitl.autopilot import SimAutopilot
from sitl.camera import VirtualCamera
from sitl.config import SimulationConfig
from sitl.geometry import WorldGeometry
from sitl.metrics import FlightMetrics, count_sidesteps, free_distance_m
from sitl.runner import VEHICLE_RADIUS_M, build_vehicle
from sitl.world import World
from vision.pipeline import VisionPipeline
from vision.translation import CameraVelocity
from vision.types import BodyRates, Frame, RegionFlow

log = logging.getLogger("beesight.sim")
COMPANION = mavlink.MAVLink(None, 1, 191)
CENTRING_EVERY = 5  # frames between centring probes (two sphere-traced rays each)
BLOCKED_END_S = 5.0  # a frontal hold this long ends the flight (the controller holds for good)
CHECK_PERIOD_S = 0.05  # collision and goal checks (5 cm at 1 m/s; walls are 20 cm thick)


class FlightEnd(enum.Enum):
    GOAL_REACHED = "goal_reached"
    COLLISION = "collision"
    TIMEOUT = "timeout"
    TAKEOFF_FAILED = "takeoff_failed"
    BLOCKED = "blocked"  # held short of a surface ahead for BLOCKED_END_S: it will not move on


@dataclass
class Sample:
    t_s: float
    pos: tuple[float, float, float]
    vel: tuple[float, float, float]
    yaw: float
    clearance_m: float


@dataclass
class FrameRecord:
    t_s: float
    rf: RegionFlow | None
    decision: ControlDecision
    centring_m: float | None


@dataclass
class FlightResult:
    metrics: FlightMetrics
    samples: list[Sample]
    frames: list[FrameRecord]
    snapshot: dict | None = None
    wall_s: float = 0.0
    extra: dict = field(default_factory=dict)


class LockstepFlight:
    def __init__(
        self,
        cfg: SimulationConfig,
        world: World,
        duration_s: float = 40.0,
        takeoff_m: float | None = None,
        tlog_path: Path | None = None,
        video_path: Path | None = None,
        progress: bool = False,
    ) -> None:
        self.cfg = cfg
        self.world = world
        self.duration_s = duration_s
        self.takeoff_m = takeoff_m or cfg.control.altitude.target_height_m
        self.vehicle = build_vehicle(world, cfg)
        self.ap = SimAutopilot(self.vehicle, ready_after_s=cfg.sitl.ready_after_s)
        self.camera = VirtualCamera(
            world, cfg.camera, cfg.sitl.camera, np.random.default_rng([cfg.sitl.seed, 2])
        )
        self.pipeline = VisionPipeline(cfg.vision, cfg.camera.intrinsics())
        self.controller = AvoidanceController(cfg.control, build_evaluator(cfg.control))
        self.geometry = WorldGeometry(world)
        self.tlog = TlogWriter(tlog_path) if tlog_path else None
        self.video_path = video_path
        self.progress = progress
        self._tick_s = 1.0 / cfg.sitl.autopilot_hz
        self.frame_ms: list[float] = []  # vision + control per frame (wall ms)
        self.on_frame = None  # optional callback(t_s) after each frame (soak sampling)
        self.keep_frames: int | None = None  # keep only the newest N frame records (soak)
        # wall seconds per stage of the avoidance phase (bench sitl prints them)
        self.stage_wall_s = dict.fromkeys(("render", "vision_control", "physics_autopilot"), 0.0)

    # ------------------------------------------------------------------ plumbing
    def _send(self, msg) -> None:
        if self.tlog is not None:
            self.tlog.write(self.vehicle.time_s, msg.pack(COMPANION))
        self.ap.handle(msg)

    def _tick(self) -> None:
        self.vehicle.advance(self.vehicle.time_s + self._tick_s)
        self.ap.tick()
        if self.tlog is not None:
            for m in self.ap.outbox:
                self.tlog.write(self.vehicle.time_s, m.pack(self.ap.mav))
        self.ap.outbox.clear()

    def _command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self._send(COMPANION.command_long_encode(1, 1, cmd, 0, *p))

    def _take_off(self) -> bool:
        while not self.ap.ready:
            self._tick()
        self._command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
        self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        self._command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, self.takeoff_m)
        t_end = self.vehicle.time_s + 20.0
        while self.ap.takeoff_alt_m is not None and self.vehicle.time_s < t_end:
            self._tick()
        return self.ap.flying and self.ap.takeoff_alt_m is None

    def _centring(self, s) -> float | None:
        """Half the difference of the free distances to the left and right (both seen)."""
        c, sn = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
        left = free_distance_m(self.geometry, s.position_ned_m, (sn, -c), s.time_s)
        right = free_distance_m(self.geometry, s.position_ned_m, (-sn, c), s.time_s)
        if math.isinf(left) or math.isinf(right):
            return None
        return abs(left - right) / 2.0

    # ------------------------------------------------------------------ the flight
    def run(self) -> FlightResult:
        wall0 = time.perf_counter()
        samples: list[Sample] = []
        frames = deque(maxlen=self.keep_frames)
        samples = deque(maxlen=None if self.keep_frames is None else 10 * self.keep_frames)
        snapshot = None
        writer = None
        if not self._take_off():
            return self._result(FlightEnd.TAKEOFF_FAILED, samples, frames, None, wall0, 0.0)
        t0 = self.vehicle.time_s
        start = self.vehicle.state.position_ned_m
        frame_period = 1.0 / self.cfg.camera.fps
        next_frame = t0
        next_sample = next_check = t0
        n_frames = 0
        wall_avoid0 = time.perf_counter()
        stage = self.stage_wall_s
        rate_sum, rate_n = np.zeros(3), 0
        blocked_since = None
        end = FlightEnd.TIMEOUT
        collision = None
        while self.vehicle.time_s - t0 < self.duration_s:
            s = self.vehicle.state
            t = self.vehicle.time_s
            if t + 1e-9 >= next_frame:
                next_frame += frame_period
                tr0 = time.perf_counter()
                rendered = self.camera.render(
                    s.position_ned_m, s.roll_rad, s.pitch_rad, s.yaw_rad, t
                )
                frame = Frame(rendered.bgr, t, n_frames)
                n_frames += 1
                tf0 = time.perf_counter()
                stage["render"] += tf0 - tr0
                vb = s.rotation().T @ np.asarray(s.velocity_ned_m_s)  # as the link estimates
                # the mean body rates over the frame interval, as the companion averages the
                # ATTITUDE messages between frames
                rates = BodyRates(*(rate_sum / rate_n if rate_n else s.rates_body_rad_s))
                rate_sum, rate_n = np.zeros(3), 0
                rf = self.pipeline.process(frame, rates, CameraVelocity(vb[0], vb[1], vb[2]))
                d = self.controller.step(rf, t, s.height_m - (-self.ap.home_ned_m[2]))
                tf1 = time.perf_counter()
                stage["vision_control"] += tf1 - tf0
                self.frame_ms.append(1e3 * (tf1 - tf0))
                if self.keep_frames is not None:
                    del self.frame_ms[: -10 * self.keep_frames]
                if self.on_frame is not None:
                    self.on_frame(t - t0)
                sp = d.setpoint
                self._send(
                    COMPANION.set_position_target_local_ned_encode(
                        int(t * 1000),
                        1,
                        1,
                        mavlink.MAV_FRAME_BODY_OFFSET_NED,
                        0x05C7,
                        0,
                        0,
                        0,
                        sp.forward_m_s,
                        sp.right_m_s,
                        sp.down_m_s,
                        0,
                        0,
                        0,
                        0,
                        sp.yaw_rate_rad_s,
                    )
                )
                centring = self._centring(s) if n_frames % CENTRING_EVERY == 0 else None
                frames.append(FrameRecord(t - t0, rf, d, centring))
                if d.guard is not Guard.BLOCKED_AHEAD:
                    blocked_since = None
                elif blocked_since is None:
                    blocked_since = t
                elif t - blocked_since >= BLOCKED_END_S:
                    end = FlightEnd.BLOCKED
                    break
                if snapshot is None and rf is not None and t - t0 >= 0.4 * self.duration_s:
                    snapshot = {
                        "image": self.pipeline.last_preprocessed.enhanced.copy(),
                        "field": self.pipeline.last_field,
                        "rf": rf,
                        "t_s": t - t0,
                    }
                if self.video_path is not None and rf is not None:
                    writer = self._write_video(writer, frame.image, rf)
            tp0 = time.perf_counter()
            self._tick()
            rate_sum += self.vehicle.state.rates_body_rad_s
            rate_n += 1
            stage["physics_autopilot"] += time.perf_counter() - tp0
            if self.vehicle.time_s + 1e-9 < next_check:
                continue
            next_check += CHECK_PERIOD_S
            s = self.vehicle.state
            t = self.vehicle.time_s
            clearance = self.geometry.nearest(s.position_ned_m, t)
            if t + 1e-9 >= next_sample:
                next_sample += 0.1
                samples.append(
                    Sample(
                        t - t0,
                        s.position_ned_m,
                        s.velocity_ned_m_s,
                        s.yaw_rad,
                        clearance.distance_m,
                    )
                )
                if self.progress and len(samples) % 50 == 0:
                    self._progress(t - t0)
            if clearance.distance_m < VEHICLE_RADIUS_M:
                end = FlightEnd.COLLISION
                collision = (t - t0, clearance.label, (s.position_ned_m[0], s.position_ned_m[1]))
                break
            goal = self.world.goal
            if (
                goal is not None
                and math.hypot(
                    s.position_ned_m[0] - goal.center_ne_m[0],
                    s.position_ned_m[1] - goal.center_ne_m[1],
                )
                < goal.radius_m
            ):
                end = FlightEnd.GOAL_REACHED
                break
        if self.progress:
            sys.stderr.write("\n")
        if writer is not None:
            writer.release()
        if self.tlog is not None:
            self.tlog.close()
        self.camera.release()
        result = self._result(
            end, samples, frames, collision, wall_avoid0, self.vehicle.time_s - t0, start
        )
        result.snapshot = snapshot
        return result

    def _progress(self, t: float) -> None:
        done = min(1.0, t / self.duration_s)
        bar = "#" * int(30 * done)
        sys.stderr.write(f"\r[{bar:<30}] {t:5.1f}/{self.duration_s:g} s simulated")
        sys.stderr.flush()

    def _write_video(self, writer, image, rf):
        import cv2

        from vision.draw import draw_flow

        if writer is None:
            h, w = image.shape[:2]
            writer = cv2.VideoWriter(
                str(self.video_path), cv2.VideoWriter_fourcc(*"mp4v"), self.cfg.camera.fps, (w, h)
            )
        overlay = draw_flow(
            self.pipeline.last_preprocessed.enhanced,
            self.pipeline.last_field,
            self.cfg.vision.regions,
            rf,
            arrow_scale_s=rf.dt_s * 3,
        )
        writer.write(cv2.resize(overlay, (image.shape[1], image.shape[0])))
        return writer

    def _result(
        self, end: FlightEnd, samples, frames, collision, wall0: float, flown_s: float, start=None
    ) -> FlightResult:
        wall = time.perf_counter() - wall0
        pos = np.array([s.pos for s in samples]) if samples else np.zeros((0, 3))
        vel = np.array([s.vel for s in samples]) if samples else np.zeros((0, 3))
        speed = np.hypot(vel[:, 0], vel[:, 1]) if len(vel) else np.zeros(0)
        path = (
            float(np.sum(np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1)))
            if len(pos) > 1
            else 0.0
        )
        goal = self.world.goal
        progress = 0.0
        if goal is not None and start is not None and len(pos):
            d0 = math.hypot(goal.center_ne_m[0] - start[0], goal.center_ne_m[1] - start[1])
            d1 = math.hypot(goal.center_ne_m[0] - pos[-1, 0], goal.center_ne_m[1] - pos[-1, 1])
            progress = 1.0 if end is FlightEnd.GOAL_REACHED else max(0.0, 1.0 - d1 / d0)
        centring = [f.centring_m for f in frames if f.centring_m is not None]
        right_cmd = np.array([f.decision.setpoint.right_m_s for f in frames])
        clearance_at_frames = (
            np.interp(
                [f.t_s for f in frames], [s.t_s for s in samples], [s.clearance_m for s in samples]
            )
            if samples and frames
            else np.zeros(len(frames))
        )
        m = FlightMetrics(
            exit_reason=end.value,
            collided=end is FlightEnd.COLLISION,
            collision_t_s=collision[0] if collision else None,
            collision_with=collision[1] if collision else "",
            collision_ne_m=collision[2] if collision else None,
            min_clearance_m=float(min((s.clearance_m for s in samples), default=math.inf)),
            goal_reached=end is FlightEnd.GOAL_REACHED,
            progress_fraction=progress,
            flight_time_s=flown_s,
            path_length_m=path,
            mean_speed_m_s=float(speed.mean()) if speed.size else 0.0,
            max_speed_m_s=float(speed.max()) if speed.size else 0.0,
            centring_error_m=float(np.mean(centring)) if centring else None,
            lateral_effort_m_s=float(np.mean(np.abs(right_cmd))) if right_cmd.size else 0.0,
            needless_sidesteps=count_sidesteps(right_cmd, clearance_at_frames),
            real_time_factor=flown_s / wall if wall > 0 else 0.0,
        )
        return FlightResult(m, samples, frames, wall_s=wall)


def write_run_folder(out: Path, cfg_text: str, result: FlightResult) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(cfg_text)
    (out / "metrics.json").write_text(json.dumps(result.metrics.as_dict(), indent=2))
    with open(out / "trajectory.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "t_s",
                "north_m",
                "east_m",
                "down_m",
                "vn_m_s",
                "ve_m_s",
                "vd_m_s",
                "yaw_rad",
                "clearance_m",
            ]
        )
        for s in result.samples:
            w.writerow(
                [
                    f"{s.t_s:.2f}",
                    *(f"{v:.3f}" for v in s.pos),
                    *(f"{v:.3f}" for v in s.vel),
                    f"{s.yaw:.4f}",
                    f"{s.clearance_m:.3f}",
                ]
            )
    with open(out / "frames.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        columns = (*FLOW_COLUMNS, *DECISION_COLUMNS)
        w.writerow(["t_s", *columns])
        for f in result.frames:
            values = {**flow_columns(f.rf), **decision_columns(f.decision, f.decision.setpoint)}
            w.writerow([f"{f.t_s:.2f}", *cells(values, columns)])
