"""What a lockstep flight records, and what is made of it: the companion's frames, the
report's flow snapshot, a mission's record, the flight's metrics and its run folder."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from beesight.control.types import ControlDecision, FrontalEvidence, VelocitySetpoint
from beesight.sitl.flights.metrics import FlightMetrics, count_sidesteps
from beesight.sitl.flights.monitor import Collision, FlightEnd, Sample
from beesight.sitl.flights.runner import write_trajectory
from beesight.sitl.world.model import World
from beesight.vision.types import RegionFlow


@dataclass
class FrameRecord:
    """One frame as the companion processed it (times from the start of avoidance)."""

    t_s: float
    rf: RegionFlow | None
    decision: ControlDecision
    centring_m: float | None
    sent: VelocitySetpoint | None = None  # what went out for it (None: silent)
    reason: str = "engaged"  # the companion's failsafe state
    latency_ms: float | None = None  # frame to setpoint, on the companion's clock
    process_ms: float = 0.0  # wall time of its vision + control (not part of the flight)
    free_m: tuple[float, float, float] | None = None  # left, right, ahead at a sidestep's start
    frontal: FrontalEvidence | None = None  # what the frontal stage decided from (frames.csv)


@dataclass(frozen=True)
class FlowSnapshot:
    """A frame with its flow field and regions, for the report's Fig. 2."""

    image: np.ndarray
    field: object
    rf: RegionFlow
    t_s: float


@dataclass(frozen=True)
class MissionRecord:
    """What a mission script flew: the targets it was given, how each leg ended, its events,
    and whether the world's goal region was reached on the way."""

    script: str
    targets: list
    legs: list
    events: list
    goal_reached: bool
    origin_ne_m: tuple[float, float] = (0.0, 0.0)  # the local frame's origin in the world

    def as_dict(self) -> dict:
        def ne(p):
            return [round(p[0], 3), round(p[1], 3)]

        return {
            "script": self.script,
            "goal_reached": self.goal_reached,
            "origin_ne_m": ne(self.origin_ne_m),
            "targets": [
                {"north_m": t.north_m, "east_m": t.east_m, "radius_m": t.radius_m, "label": t.label}
                for t in self.targets
            ],
            "legs": [
                {
                    "end": leg.end.value,
                    "position_ne_m": ne(leg.position_ne_m),
                    "duration_s": round(leg.duration_s, 2),
                    "to_go_m": None if leg.to_go_m is None else round(leg.to_go_m, 3),
                    "turns": leg.turns,
                }
                for leg in self.legs
            ],
            "events": [
                {
                    "kind": e.kind.value,
                    "time_s": round(e.time_s, 2),
                    "position_ne_m": ne(e.position_ne_m),
                    "detail": e.detail,
                }
                for e in self.events
            ],
        }


@dataclass
class FlightResult:
    metrics: FlightMetrics
    samples: list[Sample]
    frames: list[FrameRecord]
    snapshot: FlowSnapshot | None = None
    wall_s: float = 0.0
    companion: dict = field(default_factory=dict)  # the companion's summary (latency, link)
    mission: MissionRecord | None = None


def flight_metrics(
    world: World,
    end: FlightEnd,
    samples: list[Sample],
    frames: list[FrameRecord],
    collisions: list[Collision],
    flown_s: float,
    wall_s: float,
    start_ne: tuple[float, float] | None,
    goal_reached: bool | None = None,
) -> FlightMetrics:
    """The flight's metrics from the truth samples and the companion's frames. Pure.
    ``goal_reached``: whether the world's goal was reached, when the end does not say (a
    mission script flies on through it)."""
    if goal_reached is None:
        goal_reached = end is FlightEnd.GOAL_REACHED
    pos = np.array([s.pos for s in samples]) if samples else np.zeros((0, 3))
    vel = np.array([s.vel for s in samples]) if samples else np.zeros((0, 3))
    speed = np.hypot(vel[:, 0], vel[:, 1]) if len(vel) else np.zeros(0)
    path = (
        float(np.sum(np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1))) if len(pos) > 1 else 0.0
    )
    goal = world.goal
    progress = 0.0
    if goal is not None and start_ne is not None and len(pos):
        d0 = goal.remaining_m(start_ne) or 1.0
        d1 = goal.remaining_m(pos[-1])
        progress = 1.0 if goal_reached else max(0.0, 1.0 - d1 / d0)
    centring = [f.centring_m for f in frames if f.centring_m is not None]
    right_cmd = np.array([f.sent.right_m_s if f.sent else 0.0 for f in frames])
    free_at_frames = np.array(
        [f.free_m if f.free_m is not None else (math.inf, math.inf, 0.0) for f in frames]
    ).reshape(-1, 3)
    hit = collisions[0] if collisions else None
    return FlightMetrics(
        exit_reason=end.value,
        collided=bool(collisions),
        collision_t_s=hit.t_s if hit else None,
        collision_with=hit.label if hit else "",
        collision_ne_m=(hit.position_ned_m[0], hit.position_ned_m[1]) if hit else None,
        min_clearance_m=float(min((s.clearance_m for s in samples), default=math.inf)),
        goal_reached=goal_reached,
        progress_fraction=progress,
        flight_time_s=flown_s,
        path_length_m=path,
        mean_speed_m_s=float(speed.mean()) if speed.size else 0.0,
        max_speed_m_s=float(speed.max()) if speed.size else 0.0,
        centring_error_m=float(np.mean(centring)) if centring else None,
        lateral_effort_m_s=float(np.mean(np.abs(right_cmd))) if right_cmd.size else 0.0,
        needless_sidesteps=count_sidesteps(right_cmd, free_at_frames),
        real_time_factor=flown_s / wall_s if wall_s > 0 else 0.0,
    )


def write_run_folder(out: Path, cfg_text: str, result: FlightResult) -> None:
    """config.toml, metrics.json, trajectory.csv and summary.json beside the companion's own
    logs (frames.csv, timing.csv, companion.tlog, companion.log) and sim.tlog."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(cfg_text)
    (out / "metrics.json").write_text(json.dumps(result.metrics.as_dict(), indent=2))
    (out / "summary.json").write_text(json.dumps(result.companion, indent=2))
    if result.mission is not None:
        (out / "mission.json").write_text(json.dumps(result.mission.as_dict(), indent=2))
    write_trajectory(out / "trajectory.csv", result.samples)
