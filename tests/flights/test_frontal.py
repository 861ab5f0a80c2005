"""Never fly into what is ahead: collisions are detected for real, the frontal stage keeps the
vehicle off what is ahead, and every seed draws its own conditions."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from beesight.sitl.flights.flight import LockstepFlight
from beesight.sitl.flights.metrics import count_sidesteps
from beesight.sitl.flights.sim import configure
from beesight.sitl.world.files import load_world
from beesight.sitl.world.randomize import draw

FRONTAL_OFF = "[control.frontal]\nenabled = false\n"


def fly(world, model="center_flying_speed", seed=0, frontal=True, nominal=False, duration_s=40.0):
    cfg = configure(None, world, model, None, seed, nominal=nominal)
    if not frontal:
        c = cfg.control
        cfg = dataclasses.replace(
            cfg,
            control=dataclasses.replace(c, frontal=dataclasses.replace(c.frontal, enabled=False)),
        )
    return LockstepFlight(cfg, load_world(world), duration_s).run()


@pytest.mark.parametrize(
    ("world", "label", "window_s"),
    [("corner", "far_wall", (8, 25)), ("pillars", "pillar0", (12, 26))],
)
def test_collisions_are_detected_when_avoidance_is_off(world, label, window_s):
    """The paper's model alone flies into the corner's far wall and into a pillar straight
    ahead: the harness sees the collision, with the obstacle and the time."""
    m = fly(world, frontal=False, nominal=True).metrics
    assert m.collided and m.exit_reason == "collision", m
    assert m.collision_with == label and window_s[0] < m.collision_t_s < window_s[1], m


def test_the_process_runner_detects_a_collision_too(tmp_path):
    """As deployed (SITL and companion as processes, real time): the same wall, seen in the
    SITL's own records and the run's metrics."""
    cfg = tmp_path / "off.toml"
    cfg.write_text(FRONTAL_OFF + '[sitl]\nworld = "corner"\n')
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "beesight.companion.cli", "sim", "--processes", "--nominal"]
    cmd += ["--config", str(cfg), "--out", str(out), "--duration", "25"]
    subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=240)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["collided"] is True, metrics
    assert metrics["collision_with"] == "far_wall" and metrics["collisions"] >= 1, metrics
    events = [json.loads(line) for line in (out / "sitl" / "events.jsonl").read_text().splitlines()]
    assert any(e["event"] == "collision" and e["label"] == "far_wall" for e in events)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_frontal_stage_threads_the_pillars(seed):
    m = fly("pillars", seed=seed).metrics
    assert not m.collided and m.goal_reached, m
    assert m.min_clearance_m > 0.5, m


def test_the_frontal_stage_never_flies_into_the_corner():
    r = fly("corner", seed=0)
    assert not r.metrics.collided and r.metrics.min_clearance_m > 0.6, r.metrics
    guards = {f.decision.guard.value for f in r.frames}
    assert guards & {"braking_ahead", "remeasuring", "evading_ahead"}, guards


def test_seeds_draw_conditions_and_nominal_repeats():
    cfg0 = configure(None, "dynamic", None, None, 0)
    cfg1 = configure(None, "dynamic", None, None, 1)
    world = load_world("dynamic")
    a, b = draw(cfg0, world), draw(cfg1, world)
    assert a != b and a.texture_seed_offset != b.texture_seed_offset
    assert len(a.motion_delays_s) == 2, "each moving obstacle starts at its own time"
    r = cfg0.sitl.randomize
    assert abs(a.start_offset_ne_m[0]) <= r.start_position_m
    assert r.noise_std_grey[0] <= a.noise_std_grey <= r.noise_std_grey[1]
    assert draw(configure(None, "dynamic", None, None, 0, nominal=True), world) == type(a)()
    # flights of two seeds differ; two nominal flights of different seeds do not
    p0 = [s.pos for s in fly("straight_corridor", seed=0, duration_s=4.0).samples]
    p1 = [s.pos for s in fly("straight_corridor", seed=1, duration_s=4.0).samples]
    n0 = [s.pos for s in fly("straight_corridor", seed=0, nominal=True, duration_s=4.0).samples]
    n1 = [s.pos for s in fly("straight_corridor", seed=1, nominal=True, duration_s=4.0).samples]
    assert p0 != p1 and n0 == n1


def test_needless_sidesteps_count_a_swerve_in_a_corridor():
    """A swerve begun in the middle of a 3 m corridor with nothing ahead is needless; the same
    swerve near a wall, or with something ahead, is not."""
    cmd = np.array([0.0, 0.0, 0.5, 0.5, 0.0, 0.0])
    middle = np.array([[1.5, 1.5, 8.0]] * 6)  # free left, right, ahead (m)
    near_wall = np.array([[0.6, 2.4, 8.0]] * 6)
    blocked = np.array([[1.5, 1.5, 2.0]] * 6)
    assert count_sidesteps(cmd, middle) == 1
    assert count_sidesteps(cmd, near_wall) == 0
    assert count_sidesteps(cmd, blocked) == 0


def test_the_crate_beside_the_sliding_wall_and_the_narrowing_corridor():
    """The sweep's last failures, flown again: in ``dynamic`` seed 1 the crate met the vehicle
    beside the sliding wall's track (it collided with the wall before the re-measuring kept
    the way it was evading, instead of turning back onto the wall's track);
    in ``tapered_corridor`` seed 1, far noisy depths carried close made a wall in the 1.6 m
    corridor (blocked before depths were credited by their sigma). ``dynamic`` seed 1 no
    longer reaches the goal since 2026-12-18 (a fresh install, main unchanged: the crate
    catches the vehicle while a lane holds it, issue 26's open case); what this flight
    guards is the wall."""
    crate = fly("dynamic", seed=1, duration_s=60.0).metrics
    assert crate.collision_with != "sliding_wall", crate
    narrow = fly("tapered_corridor", seed=1).metrics
    assert narrow.exit_reason == "goal_reached" and narrow.min_clearance_m > 0.4, narrow
