"""The paper's results as SITL flight tests: each flies the companion's own loop for real, in
lockstep (deterministic).

Each frame's setpoint leaves a fixed 20 ms after the frame (a board's frame-to-setpoint
latency: ~10 ms of vision + control on a Raspberry Pi 4 class CPU, plus the camera's delivery
and the serial link), not the compute time measured on the machine running the tests, so a
test's outcome does not depend on how fast that machine is."""

import dataclasses

import numpy as np
import pytest

from beesight.control.config import FrontalConfig
from beesight.sitl.flights.flight import FlightEnd, LockstepFlight
from beesight.sitl.flights.sim import configure
from beesight.sitl.world.files import load_world
from beesight.sitl.world.model import Start

BOARD_LATENCY_MS = 20.0


def fly(world_name, model, duration_s=40.0, start_east_m=None, seed=0, frontal=False):
    """The paper's models (``frontal=False``: the frontal stage off, as the paper flew them;
    test_frontal.py flies them with it), at the board's latency, in the world as written
    (``--nominal``: these characterise the models; the benchmark draws conditions)."""
    cfg = configure(None, world_name, model, None, seed, nominal=True)
    sitl = dataclasses.replace(
        cfg.sitl, compute_latency="fixed", compute_latency_ms=BOARD_LATENCY_MS
    )
    cfg = dataclasses.replace(cfg, sitl=sitl)
    control = dataclasses.replace(cfg.control, frontal=FrontalConfig(enabled=frontal))
    cfg = dataclasses.replace(cfg, control=control)
    world = load_world(world_name)
    if start_east_m is not None:
        n, _, d = world.start.position_ned_m
        world = dataclasses.replace(world, start=Start((n, start_east_m, d)))
    return LockstepFlight(cfg, world, duration_s).run()


def test_center_flying_keeps_to_the_middle_of_the_straight_corridor():
    r = fly("straight_corridor", "center_flying", start_east_m=0.8)
    m = r.metrics
    assert not m.collided and m.goal_reached
    late = [abs(s.pos[1]) for s in r.samples if s.t_s > 10.0]
    assert max(late) < 0.2, "converged to the centre line from 0.8 m off"
    assert m.centring_error_m < 0.25


def test_speed_control_slows_where_the_corridor_narrows():
    r = fly("tapered_corridor", "center_flying_speed")
    assert not r.metrics.collided and r.metrics.goal_reached
    speed = {s.pos[0]: np.hypot(s.vel[0], s.vel[1]) for s in r.samples}
    wide = np.mean([v for n, v in speed.items() if 2.0 < n < 5.0])
    narrow = np.mean([v for n, v in speed.items() if 21.0 < n < 28.0])
    assert narrow < 0.8 * wide, (wide, narrow)


def _bay_drift(r):
    left = min(s.pos[1] for s in r.samples if 7.0 < s.pos[0] < 14.0)
    right = max(s.pos[1] for s in r.samples if 17.0 < s.pos[0] < 24.0)
    return max(-left, right)


def test_center_flying_drifts_to_side_openings_and_turn_at_threshold_does_not():
    center = fly("side_openings_corridor", "center_flying")
    threshold = fly("side_openings_corridor", "turn_at_threshold")
    assert _bay_drift(center) > 0.4, "center flying is drawn towards the openings"
    assert _bay_drift(threshold) < 0.1, "turn at threshold flies straight past"
    assert threshold.metrics.needless_sidesteps == 0
    assert not center.metrics.collided and not threshold.metrics.collided


def test_turn_at_threshold_flies_the_complex_path_without_collision():
    r = fly("zigzag", "turn_at_threshold")
    assert r.metrics.goal_reached and not r.metrics.collided


def test_turn_at_threshold_gets_through_the_steep_turn():
    r = fly("turn_corridor", "turn_at_threshold", duration_s=40.0)
    m = r.metrics
    assert m.goal_reached and not m.collided, m
    assert m.min_clearance_m > 0.6, "rounds the bend, does not scrape the outer wall"
    in_leg_two = [s for s in r.samples if s.pos[0] > 14.0]
    assert in_leg_two and max(s.vel[1] for s in in_leg_two) > 0.4, "sidesteps along leg two"


def test_turn_at_threshold_stops_short_of_the_wall_at_a_blind_corner():
    """A 90-degree corner cannot be flown with a fixed heading: the frontal stage brakes short
    of the far wall (surface at north 16.9 m) and never reaches it; held there it re-measures
    by sidestepping slowly, along the wall."""
    r = fly("corner", "turn_at_threshold", duration_s=25.0, frontal=True)
    assert not r.metrics.collided and r.metrics.min_clearance_m > 0.6, r.metrics
    guards = [f.decision.guard.value for f in r.frames]
    assert "braking_ahead" in guards and {"remeasuring", "evading_ahead"} & set(guards)
    assert max(s.pos[0] for s in r.samples) < 16.9 - 0.6, "stayed short of the far wall"


def test_center_flying_evades_the_moving_obstacles():
    """Timing decides this world for the paper's models: the oncoming crate is nearly
    head-on, which none of them reads. Swept over fixed latencies (0, 5, 10, 15, 20, 25,
    30, 40 ms) through the one loop, center flying reaches the goal in 6 of 8 with 0.27-0.46
    m of clearance and hits the crate at 0 and 10 ms; the old lockstep copy of the loop
    passed with 0.32 m. At the board's 20 ms it passes without contact (0.275 m: 2.5 cm
    beyond the vehicle's radius). The frontal stage and randomized timing, which turn this
    into a statistic, are the subject of the issue "Never fly into what is ahead"."""
    r = fly("dynamic", "center_flying", duration_s=60.0)
    assert r.metrics.goal_reached and not r.metrics.collided, r.metrics
    assert r.metrics.min_clearance_m > 0.25, "passes the crate and the sliding wall"


@pytest.mark.parametrize("world", ["textureless_corridor", "dark_room"])
def test_blank_or_dark_walls_make_it_hold_not_speed(world):
    r = fly(world, "center_flying_speed", duration_s=15.0)
    assert not r.metrics.collided
    assert r.metrics.max_speed_m_s < 0.5, "the low-confidence policy holds or crawls"
    guards = {f.decision.guard.value for f in r.frames}
    assert guards & {"blind_frame", "blind_sides"}, guards


def test_a_flight_repeats_exactly_from_its_seed():
    a = fly("pillars", "center_flying", duration_s=8.0, seed=3)
    b = fly("pillars", "center_flying", duration_s=8.0, seed=3)
    assert [s.pos for s in a.samples] == [s.pos for s in b.samples]
    assert a.metrics.exit_reason == b.metrics.exit_reason
    assert a.metrics.min_clearance_m == b.metrics.min_clearance_m


def test_exit_reasons_are_named():
    assert {e.value for e in FlightEnd} >= {"goal_reached", "collision", "timeout", "blocked"}
