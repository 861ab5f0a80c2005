"""The frontal stage's measurement and escape, frame by frame (control.frontal): what it
counts as a surface ahead, and how it gets out of the way of something coming."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from beesight.control.config import ControlConfig
from beesight.control.controller import AvoidanceController, build_evaluator
from beesight.control.frontal import FrontalStage
from beesight.control.types import Guard
from beesight.vision.ahead import AheadPoints
from beesight.vision.translation import CameraVelocity
from tests.test_controller import FRONTAL_ON, flow, seen, wall


def pile(t, forward_m, relative_sigma, speed_m_s=1.0):
    """A frame at ``speed_m_s`` with a post straight ahead at ``forward_m`` (30 samples),
    their inverse depth known to ``relative_sigma`` of itself."""
    n = 30
    z = np.full(n, forward_m, np.float32)
    x = np.tile(np.array([-0.1, 0.0, 0.1], np.float32), n // 3)
    y = np.repeat(np.linspace(-0.3, 0.2, n // 3).astype(np.float32), 3)
    ahead = AheadPoints(
        x=x / z,
        y=y / z,
        rho_per_m=1.0 / z,
        sigma_per_m=np.float32(relative_sigma) / z,
        velocity=CameraVelocity(speed_m_s, 0.0, 0.0),
        timestamp_s=t,
    )
    return replace(flow(2.0, 2.0, t=t), forward_m_s=speed_m_s, ahead=ahead)


def fly_past_a_measurement(relative_sigma):
    """Seen three frames at 3 m, then flown toward for 1.2 s with nothing new measured."""
    stage = FrontalStage(FRONTAL_ON)
    t = 0.0
    for _ in range(3):
        t += 0.1
        stage.observe(pile(t, 3.0, relative_sigma), t, 1.5, (1.0, 0.0))
    first = stage.ahead_m
    for _ in range(12):
        t += 0.1
        stage.observe(replace(pile(t, 3.0, 0.0), ahead=None), t, 1.5, (1.0, 0.0))
    return first, stage.ahead_m


def test_a_far_noisy_depth_carried_close_is_not_a_near_surface():
    """A depth measured to 30 % at 3 m (+-0.9 m) says little about 1.8 m: carried there by
    the vehicle's motion, it no longer counts (the minimum over many such points made
    phantom walls in a narrow corridor); the same points measured to 2 % still do."""
    first, later = fly_past_a_measurement(0.30)
    assert 2.5 < first < 3.1, first
    assert math.isinf(later), later
    first, later = fly_past_a_measurement(0.02)
    assert 2.5 < first < 3.1 and 1.6 < later < 2.0, (first, later)


def test_something_coming_is_stepped_aside_from_or_backed_away_from():
    """Held 1.2 m short of a wide wall (no clear way within reach) while what is ahead looms
    (something coming head-on): with a side free the vehicle steps aside at the evade speed;
    with both sides closed beside it, it backs away the way it came; with nothing looming it
    never goes backwards."""
    sides = [(x, 0.5) for x in (0.55, 0.58, 0.61, -0.6, -0.62, -0.64)]

    def run(looming_s, boxed=False):
        cfg = ControlConfig(model="center_flying", frontal=FRONTAL_ON)
        c = AvoidanceController(cfg, build_evaluator(cfg))
        for i in range(15):
            rf = seen(0.1 * i, wall(1.2, 4.0) + (sides if boxed else []), speed_m_s=0.0)
            rf = replace(rf, ahead=replace(rf.ahead, looming_s=looming_s))
            d = c.step(rf, 0.1 * i, 1.5)
        return d

    d = run(0.8)
    assert d.guard is Guard.EVADING_AHEAD, d
    assert d.setpoint.forward_m_s == 0.0 and abs(d.setpoint.right_m_s) > 0.5, d.setpoint
    boxed = run(0.8, boxed=True)
    assert boxed.guard is Guard.RETREATING, boxed
    assert boxed.setpoint.forward_m_s < -0.3 and boxed.setpoint.right_m_s == 0.0, boxed
    quiet = run(math.inf)
    assert quiet.setpoint.forward_m_s >= 0.0, quiet


def test_held_short_while_evading_it_re_measures_on_the_way_it_was_going():
    """Sidestepping right past a post when a wall closes the way ahead: the re-measuring goes
    on to the right (in a maze the opening is often the next step that way) even though the
    region flow reads the right as nearer; turning back wasted a maze's time."""
    from beesight.control.types import Phase

    stage = FrontalStage(FRONTAL_ON)
    post = [(-0.2, 2.5), (-0.1, 2.5)]  # left of the path: the nearest clear way is right
    t = 0.0
    for _ in range(4):
        t += 0.1
        rf = seen(t, post, left=2.0, right=6.0)
        stage.observe(rf, t, 1.5, (1.0, 0.0))
        _, right, _ = stage.shape(1.0, 0.0, Guard.NORMAL, rf, 0.1)
    assert stage.phase is Phase.EVADING and right > 0.0
    assert stage._open_side(rf) == -1  # by the flow alone, the left is the open side
    for _ in range(4):
        t += 0.1
        rf = seen(t, wall(1.0), speed_m_s=0.0, left=2.0, right=6.0)
        stage.observe(rf, t, 1.5, (0.0, 0.0))
        forward, right, guard = stage.shape(0.0, 0.0, Guard.NORMAL, rf, 0.1)
    assert stage.phase is Phase.REMEASURING and guard is Guard.REMEASURING
    assert forward == 0.0 and right > 0.0
