"""``beesight bench sitl``: simulated seconds per wall second of the vehicle + autopilot,
physics only and with the camera rendering at its frame rate, and of a whole lockstep flight
(camera at its frame rate and the configured vision pipeline and controller) on one core,
with where its wall time goes."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from beesight.companion.mavlink.dialect import mavlink, velocity_target
from beesight.control.types import VelocitySetpoint
from beesight.sitl.autopilot.ardupilot import COPTER_MODES, SimAutopilot
from beesight.sitl.config import SimulationConfig
from beesight.sitl.flights.runner import build_vehicle
from beesight.sitl.render.camera import VirtualCamera
from beesight.sitl.world.files import load_world


def _airborne(world, cfg) -> tuple:
    vehicle = build_vehicle(world, cfg)
    ap = SimAutopilot(vehicle, ready_after_s=cfg.sitl.ready_after_s)

    def tick():
        vehicle.advance(vehicle.time_s + 1.0 / cfg.sitl.autopilot_hz)
        ap.tick()
        ap.outbox.clear()

    while vehicle.time_s < cfg.sitl.ready_after_s + 0.1:
        tick()
    ap.set_mode(COPTER_MODES["GUIDED"])
    ap.arm(force=False)
    ap.takeoff(1.5)
    while ap.takeoff_alt_m is not None:
        tick()
    return vehicle, ap, tick


def _measure(world, cfg, seconds: float, sidestep: bool, camera: bool) -> float:
    vehicle, ap, tick = _airborne(world, cfg)
    cam = (
        VirtualCamera(world, cfg.camera, cfg.sitl.camera, np.random.default_rng(0))
        if camera
        else None
    )
    frame_period = 1.0 / cfg.camera.fps
    gcs = mavlink.MAVLink(None, 255, 190)  # the sidestep commands' ground station
    frame = mavlink.MAV_FRAME_BODY_OFFSET_NED
    next_frame = vehicle.time_s
    t_end = vehicle.time_s + seconds
    n = 0
    wall0 = time.perf_counter()
    sim0 = vehicle.time_s
    while vehicle.time_s < t_end:
        if sidestep and n % 10 == 0:
            right = 1.0 if (n // 200) % 2 == 0 else -1.0
            ap.handle(
                velocity_target(gcs, VelocitySetpoint(0.5, right, 0.0, 0.0, 0.0), frame=frame)
            )
        tick()
        n += 1
        if cam is not None and vehicle.time_s + 1e-9 >= next_frame:
            s = vehicle.state
            cam.capture(s.position_ned_m, s.roll_rad, s.pitch_rad, s.yaw_rad, vehicle.time_s)
            next_frame += frame_period
    wall = time.perf_counter() - wall0
    if cam is not None:
        cam.release()
    return (vehicle.time_s - sim0) / wall


def run(
    cfg: SimulationConfig, seconds: float = 30.0, against: str | None = None, rounds: int = 3
) -> None:
    world = load_world(cfg.sitl.world)
    print(
        f"beesight bench sitl: {seconds:g} simulated s each in {world.name}; physics "
        f"{cfg.sitl.physics_hz:g} Hz, controller {cfg.sitl.control_hz:g} Hz, autopilot "
        f"{cfg.sitl.autopilot_hz:g} Hz; camera {cfg.camera.width_px}x{cfg.camera.height_px} "
        f"at {cfg.camera.fps:g} fps"
    )
    print(f"{'case':<30}{'x real time':>12}")
    for label, sidestep, camera in (
        ("hover, physics only", False, False),
        ("velocity tracking, physics", True, False),
        ("hover + camera", False, True),
        ("velocity tracking + camera", True, True),
    ):
        print(f"{label:<30}{_measure(world, cfg, seconds, sidestep, camera):>11.1f}x")
    if against is None:
        flight = _flight(world, cfg, seconds)
        print(f"{'lockstep flight, one core':<30}{flight.real_time_factor:>11.1f}x")
        print_stages(flight)
        return
    from beesight.sitl.bench.sitl_against import compare

    compare(against, seconds, rounds)


@dataclass(frozen=True)
class FlightTiming:
    """A lockstep flight's real-time factor and its wall ms per simulated second by stage
    (the keys of :data:`STAGE_LABELS`)."""

    real_time_factor: float
    stages_ms: dict[str, float]


STAGE_LABELS = {
    "render": "render (the virtual camera: OpenGL, read-back)",
    "link": "companion: MAVLink in (read, decode)",
    "vision": "companion: vision pipeline",
    "control": "companion: frontal stage + fuzzy control",
    "physics": "vehicle: JSBSim + flight controller",
    "autopilot": "simulated autopilot + its MAVLink",
    "checks": "monitor: truth checks, samples",
    "other": "the rest: loop ticks, stream, logging, metrics",
}


def print_stages(flight: FlightTiming, label: str = "") -> None:
    print(f"  wall ms per simulated s{label}:")
    for key, ms in flight.stages_ms.items():
        print(f"    {STAGE_LABELS.get(key, key):<52}{ms:>7.1f}")
    print(f"    {'total':<52}{1e3 / flight.real_time_factor:>7.1f}")


def one_core() -> None:
    """Pin this process to one CPU, with OpenCV and llvmpipe single-threaded: the figure then
    means one core of the companion-class machine this runs on."""
    import cv2

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    cv2.setNumThreads(1)


def _flight(world, cfg, seconds: float) -> FlightTiming:
    """A lockstep flight (the main job's inner loop) for ``seconds`` of avoidance."""
    from beesight.sitl.flights.flight import LockstepFlight

    one_core()
    flight = LockstepFlight(cfg, world, seconds)
    result = flight.run()
    flown_s = result.metrics.flight_time_s
    stage = flight.stage_wall_s
    frames = flight.frame_stages
    per_s = {
        "render": stage.render_s,
        "link": frames.link_s,
        "vision": frames.vision_s,
        "control": frames.control_s,
        "physics": stage.physics_s,
        "autopilot": stage.autopilot_s,
        "checks": stage.checks_s,
    }
    ms = {k: 1e3 * v / flown_s for k, v in per_s.items()}
    total_ms = 1e3 / result.metrics.real_time_factor
    ms["other"] = total_ms - sum(ms.values())
    return FlightTiming(result.metrics.real_time_factor, ms)
