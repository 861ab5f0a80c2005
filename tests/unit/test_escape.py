"""The frontal stage's escape, frame by frame (control.escape, control.frontal_decision):
how it gets out of the way of something coming, and how it watches what looms."""

from __future__ import annotations

import math
from dataclasses import replace

from beesight.control.config import ControlConfig
from beesight.control.controller import AvoidanceController, build_evaluator
from beesight.control.frontal import FrontalStage
from beesight.control.types import Guard
from tests.unit.test_controller import FRONTAL_ON, PROFILE_ONLY, seen, wall
from tests.unit.test_frontal_stage import _hovered


def test_something_coming_is_stepped_aside_from_or_backed_away_from():
    """Held 1.2 m short of a wide wall (no clear way within reach) while what is ahead looms
    (something coming head-on): with a side free the vehicle steps aside at the evade speed,
    going back as it does; with both sides closed beside it, it backs away the way it came;
    with nothing looming it never goes backwards."""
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
    assert d.setpoint.forward_m_s < 0.0 and abs(d.setpoint.right_m_s) > 0.5, d.setpoint
    boxed = run(0.8, boxed=True)
    assert boxed.guard is Guard.RETREATING, boxed
    assert boxed.setpoint.forward_m_s < -0.3 and boxed.setpoint.right_m_s == 0.0, boxed
    quiet = run(math.inf)
    assert quiet.setpoint.forward_m_s >= 0.0, quiet


def test_an_escape_goes_on_until_the_band_is_clear_though_the_looming_drops_out():
    """Stepping aside from something coming, one frame without looming (the cue flickers)
    does not stop the step half way, in front of what comes: it goes on for the time the
    swept band takes to clear at the evade speed, then ends."""
    cfg = ControlConfig(model="center_flying", frontal=FRONTAL_ON)
    c = AvoidanceController(cfg, build_evaluator(cfg))

    def step(i, looming_s):
        rf = seen(0.1 * i, wall(1.2, 4.0), speed_m_s=0.0)
        return c.step(replace(rf, ahead=replace(rf.ahead, looming_s=looming_s)), 0.1 * i, 1.5)

    for i in range(15):
        d = step(i, 0.8)
    assert d.guard is Guard.EVADING_AHEAD and abs(d.setpoint.right_m_s) > 0.5, d
    side = math.copysign(1.0, d.setpoint.right_m_s)
    d = step(15, math.inf)
    assert d.guard is Guard.EVADING_AHEAD and d.setpoint.right_m_s * side > 0.5, d
    clear_s = (2 * FRONTAL_ON.path_half_width_m + 0.3) / FRONTAL_ON.evade_speed_m_s
    for i in range(16, 16 + int(clear_s * 10) + 2):
        d = step(i, math.inf)
    assert d.guard is not Guard.EVADING_AHEAD or d.setpoint.right_m_s * side <= 0.0, d


def test_held_for_a_movers_lane_it_steps_aside_from_what_comes():
    """Nothing in the path, but held short of where a mover walked (the map's lane 0.5 m
    ahead) while something looms: braking does nothing for a vehicle already held, so it
    steps aside toward a side it sees, and back; with that frame blind, it does not (a blind
    frame's looming is noise: in a textureless corridor that escape flew into the walls)."""
    from beesight.control.map_check import Clearances

    def held(guard):
        stage, rf = _hovered(FRONTAL_ON, [(2.5, 6.0), (-2.5, 6.0)])
        stage.check.clear = Clearances(2.0, 2.0, 0.5, 2.0, 2.0, 2.0, 2.0)  # the lane
        stage.looming_s = 0.8
        return stage.shape(0.0, 0.0, guard, rf, 0.1)

    forward, right, guard = held(Guard.NORMAL)
    assert forward < 0.0 and abs(right) > 0.5 and guard is Guard.EVADING_AHEAD
    forward, right, guard = held(Guard.BLIND_FRAME)
    assert forward == 0.0 and right == 0.0, (forward, right, guard)


def test_hovering_it_steps_aside_from_what_comes_though_the_path_reads_clear():
    """Hovering, nothing remembered in the path (a hovering vehicle measures no depth: a
    crate coming at it stays where it was last measured, or unseen) while something looms
    1 s from contact: it steps aside toward a side it sees, and never flies on toward what
    comes (it flew on at the cruise speed, and into the crate of ``dynamic``)."""
    stage, rf = _hovered(FRONTAL_ON, [(2.5, 6.0), (-2.5, 6.0)])
    stage.looming_s = 1.0
    assert math.isinf(stage.ahead_m)
    forward, right, guard = stage.shape(0.9, 0.0, Guard.NORMAL, rf, 0.1)
    assert forward <= 0.0 and abs(right) > 0.5 and guard is Guard.EVADING_AHEAD, (forward, right)


def test_with_no_gap_something_coming_is_escaped_toward_a_blind_side_too():
    """Held short of a wall spanning the view (no gap), the right closed beside, the left of
    this frame blind, while something looms: the escape still steps left (being hit is the
    surer harm), not only back (backing off, then held in front of what comes). Only where
    the path reads clear does it keep to sides the frame sees."""
    stage, rf = _hovered(PROFILE_ONLY, wall(1.2) + [(0.7, 0.3)])
    stage.looming_s = 0.8
    forward, right, guard = stage.shape(0.0, 0.0, Guard.BLIND_LEFT, rf, 0.1)
    assert forward <= 0.0 and right < -0.5 and guard is Guard.EVADING_AHEAD, (forward, right, guard)


def test_a_looming_reading_that_breaks_every_other_frame_is_still_acted_on():
    """Hovering, what comes reads 2.5 s to contact, then 4.1 s, then 2.5 s again, frame to
    frame (`dynamic`'s crate, 2 m off): the stage takes the median of three frames' rates,
    so it is coming on the third frame, and the step aside it starts goes on. Two frames
    running below the threshold (the old rule) never came, and the vehicle waited in the
    crate's way."""
    stage = FrontalStage(FRONTAL_ON)
    right = []
    for i, looming_s in enumerate((2.5, 4.1, 2.5, 4.1, 2.5, 4.1)):
        t = 0.1 * (i + 1)
        rf = seen(t, [(2.5, 6.0), (-2.5, 6.0)], speed_m_s=0.0)
        rf = replace(rf, ahead=replace(rf.ahead, looming_s=looming_s))
        stage.observe(rf, t, 1.5, (0.0, 0.0))
        right.append(abs(stage.shape(0.0, 0.0, Guard.NORMAL, rf, 0.1)[1]))
    assert right[:2] == [0.0, 0.0] and min(right[2:]) > 0.5, right
    # one frame near among far ones is noise: not coming
    stage = FrontalStage(FRONTAL_ON)
    for i, looming_s in enumerate((2.5, math.inf, math.inf, 2.5, math.inf, math.inf)):
        t = 0.1 * (i + 1)
        rf = seen(t, [(2.5, 6.0), (-2.5, 6.0)], speed_m_s=0.0)
        rf = replace(rf, ahead=replace(rf.ahead, looming_s=looming_s))
        stage.observe(rf, t, 1.5, (0.0, 0.0))
        assert not stage.coming, (i, stage.looming_s)


def test_what_looms_farther_off_is_approached_only_slowly():
    """Hovering with the path reading clear while something looms 5 s from contact (within
    twice the evade time, not yet near enough to step aside): the vehicle does not fly on
    at the cruise speed toward it (it did, and met `dynamic`'s crate: the depth ahead is
    stale while hovering), but creeps, slow enough that its looming is still watched."""
    from beesight.control.frontal import LOOMING_MAX_FORWARD_M_S

    stage, rf = _hovered(FRONTAL_ON, [(2.5, 6.0), (-2.5, 6.0)])
    stage.looming_s = 5.0
    forward, _, _ = stage.shape(0.9, 0.0, Guard.NORMAL, rf, 0.1)
    assert 0.0 < forward < LOOMING_MAX_FORWARD_M_S, forward
    stage.looming_s = math.inf
    forward, _, _ = stage.shape(0.9, 0.0, Guard.NORMAL, rf, 0.1)
    assert forward == 0.9, forward


def test_an_escape_steps_past_what_only_the_memory_holds_beside():
    """Held short of a wall spanning the view with points remembered just beside on both
    sides while something looms: where the map has seen the whole step clear (a door sliding
    back reads as a near surface beside it, and the map, whose cells must be hit frame after
    frame, never kept it), the escape steps that way; where the map has not seen it, the
    memory's points stand and the vehicle backs away. Either way it goes back as it steps,
    while its retreat allows."""
    from beesight.control.map_check import Clearances

    sides = [(x, 0.5) for x in (0.55, 0.58, 0.61, -0.6, -0.62, -0.64)]

    def escape(left_seen_m, retreated_m=0.0):
        stage, rf = _hovered(FRONTAL_ON, wall(1.2, 4.0) + sides)
        stage.check.clear = Clearances(0.1, 2.0, 0.5, 2.0, 0.1, left_seen_m, 2.0, 0.1, 2.0)
        stage.looming_s = 0.8
        stage.retreated_m = retreated_m
        return stage.shape(0.0, 0.0, Guard.NORMAL, rf, 0.1)

    forward, right, guard = escape(2.0)
    assert forward < 0.0 and right < -0.5 and guard is Guard.EVADING_AHEAD, (forward, right)
    forward, right, guard = escape(2.0, retreated_m=FRONTAL_ON.retreat_max_m)
    assert forward == 0.0 and right < -0.5, (forward, right)
    forward, right, guard = escape(0.3)
    assert forward < 0.0 and right == 0.0 and guard is Guard.RETREATING, (forward, right, guard)


def test_with_the_side_away_from_what_comes_blind_it_backs_away_not_toward_it():
    """Hovering with the path reading clear while something looms, the nearest of it just
    left of the path and the right of this frame blind (open ground: `head_on`'s crate
    passing on the left): the vehicle does not step left, toward it (it did, into the
    crate), but backs away; with the right seen it steps right."""
    stage, rf = _hovered(FRONTAL_ON, [(-0.7, 1.2), (-0.75, 1.2), (-0.8, 1.2), (2.5, 6.0)])
    stage.looming_s = 1.0
    forward, right, guard = stage.shape(0.0, 0.0, Guard.BLIND_RIGHT, rf, 0.1)
    assert forward < 0.0 and right == 0.0 and guard is Guard.RETREATING, (forward, right, guard)
    forward, right, guard = stage.shape(0.0, 0.0, Guard.NORMAL, rf, 0.1)
    assert right > 0.5 and guard is Guard.EVADING_AHEAD, (forward, right, guard)


def test_with_the_side_away_from_what_comes_closed_it_never_steps_toward_it():
    """Hovering beside the left wall (remembered just beside the path), clear of a cart that
    passes on the right (its nearest edge 0.6 m right of the centre line, 1 m off) while it
    looms: the way away from it is closed, and the vehicle backs away; it does not step
    right, back into the cart's way (it did, in a held-out corridor)."""
    wall_beside = [(-x, 0.5) for x in (0.55, 0.58, 0.61)]
    cart = [(0.6, 1.0), (0.65, 1.0), (0.7, 1.0)]
    stage, rf = _hovered(FRONTAL_ON, wall_beside + cart)
    stage.looming_s = 1.0
    forward, right, guard = stage.shape(0.0, 0.0, Guard.NORMAL, rf, 0.1)
    assert forward < 0.0 and right == 0.0 and guard is Guard.RETREATING, (forward, right, guard)
