"""The frontal stage's measurement, frame by frame (control.frontal): what it counts as a
surface ahead, and how it searches while held (its escape: tests/unit/test_escape.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from beesight.control.config import ControlConfig
from beesight.control.controller import AvoidanceController, build_evaluator
from beesight.control.frontal import FrontalStage
from beesight.control.types import Guard
from beesight.vision.ahead import AheadPoints
from beesight.vision.translation import CameraVelocity
from tests.unit.test_controller import FRONTAL_ON, PROFILE_ONLY, flow, seen, wall
from tests.unit.test_looming import _field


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
    """A depth measured to 20 % at 3 m (+-0.6 m) says little about 1.8 m: carried there by
    the vehicle's motion, it no longer counts (the minimum over many such points made
    phantom walls in a narrow corridor); the same points measured to 2 % still do."""
    first, later = fly_past_a_measurement(0.20)
    assert 2.5 < first < 3.1, first
    assert math.isinf(later), later
    first, later = fly_past_a_measurement(0.02)
    assert 2.5 < first < 3.1 and 1.6 < later < 2.0, (first, later)


def test_held_short_while_evading_it_re_measures_on_the_way_it_was_going():
    """Sidestepping right past a post when a wall closes the way ahead: the re-measuring goes
    on to the right (in a maze the opening is often the next step that way) even though the
    region flow reads the right as nearer; turning back wasted a maze's time."""
    from beesight.control.types import Phase

    stage = FrontalStage(PROFILE_ONLY)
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


def _held_at(wall_m, extra=(), steps=30):
    """A stage held short of a wall spanning ahead at ``wall_m`` (and ``extra`` surfaces),
    re-measuring: its commands over ``steps`` frames."""
    stage = FrontalStage(replace(FRONTAL_ON, remeasure_max_m=1.5))
    out, t = [], 0.0
    for _ in range(steps):
        t += 0.1
        rf = seen(t, wall(wall_m) + list(extra), speed_m_s=0.0)
        stage.observe(rf, t, 1.5, (0.0, 0.0))
        out.append(stage.shape(0.0, 0.0, Guard.NORMAL, rf, 0.1))
    return stage, out


def test_a_wall_spanning_ahead_does_not_close_the_sides_of_a_held_vehicle():
    """Held 0.8 m short of a wall spanning ahead (nearer than SIDE_SAFE_M, as a wall slanting
    toward the way it slides brings it): sliding along it is how the way on is found, so it
    slides (slowly: something is near beside) and eases back toward the stop distance;
    only what a sideways move would touch (a wall beside, 0.5 m ahead) closes a side."""
    from beesight.control.types import Phase

    stage, out = _held_at(0.8)
    forward, right, guard = out[-1]
    assert stage.phase is Phase.REMEASURING and guard is Guard.REMEASURING
    assert 0.0 < abs(right) <= FRONTAL_ON.remeasure_speed_m_s + 1e-9, right
    assert -0.2 <= forward < 0.0, "eases back to the stop distance"
    beside = [(0.6 + 0.02 * i, z) for i in range(3) for z in (0.35, 0.45, 0.55)]
    stage, out = _held_at(0.8, beside)
    assert all(r <= 0.0 for _, r, _ in out), "never toward the wall beside on the right"
    assert any(r < 0.0 for _, r, _ in out)
    mirrored = [(-x, z) for x, z in beside]
    stage, out = _held_at(0.8, mirrored)
    assert all(r >= 0.0 for _, r, _ in out) and any(r > 0.0 for _, r, _ in out)


def test_boxed_in_where_it_stopped_it_backs_off_and_looks_again_once():
    """Held with both sides closed at once (a narrow place, or its walls mis-tracked into
    the path): it backs off along the way it came, about REAPPROACH_M, approaches again
    (measuring anew), and only the second time ends blocked."""
    from beesight.control.held_search import REAPPROACH_M
    from beesight.control.types import Phase

    sides = [(s * (0.55 + 0.03 * i), z) for s in (1, -1) for i in range(3) for z in (0.4, 0.5)]
    stage = FrontalStage(PROFILE_ONLY)
    t, backed_m, phases = 0.0, 0.0, []
    for _ in range(80):
        t += 0.1
        fwd = -PROFILE_ONLY.retreat_speed_m_s if stage.phase is Phase.RETREATING else 0.0
        rf = seen(t, wall(1.0) + sides, speed_m_s=fwd)
        stage.observe(rf, t, 1.5, (fwd, 0.0))
        forward, right, guard = stage.shape(0.0, 0.0, Guard.NORMAL, rf, 0.1)
        backed_m -= min(forward, 0.0) * 0.1
        phases.append(stage.phase)
        assert right == 0.0, "never into a closed side"
    assert Phase.RETREATING in phases
    assert REAPPROACH_M - 0.1 <= backed_m <= REAPPROACH_M + 0.2, backed_m
    assert phases[-1] is Phase.BLOCKED
    assert phases.count(Phase.RETREATING) < 40, "backed off once"


def test_the_swept_band_is_symmetric():
    """The profile's bins have edges at 0 and +-k BIN_M: +-0.44 m is in the +-0.45 m band on
    both sides, +-0.46 m on neither (4.0 m spans put the edges at -0.4 and +0.5)."""
    from beesight.control.depth_profile import DepthProfile

    for x in (-0.44, 0.44):
        p = DepthProfile.of(np.full(6, x, np.float32), np.full(6, 2.0, np.float32))
        assert p.path(0.0, 0.45) == pytest.approx(2.0), x
    for x in (-0.46, 0.46):
        p = DepthProfile.of(np.full(6, x, np.float32), np.full(6, 2.0, np.float32))
        assert math.isinf(p.path(0.0, 0.45)), x


def test_a_far_noisy_depth_carried_close_does_not_close_a_side_either():
    """Beside the path the same rule: a wall 0.6 m to the right measured to 20 % at 2.5 m and
    carried to 0.6 m by the vehicle's motion does not close the right (it stopped a maze's
    search short of its way on); measured to 2 % it does."""

    def closed(relative_sigma):
        stage = FrontalStage(FRONTAL_ON)
        t = 0.0
        for _ in range(3):
            t += 0.1
            rf = seen(t, [(0.6 + 0.03 * i, 2.5) for i in range(4)])
            sigma = np.full(rf.ahead.count, relative_sigma / 2.5, np.float32)
            stage.observe(replace(rf, ahead=replace(rf.ahead, sigma_per_m=sigma)), t, 1.5, (1, 0))
        for _ in range(16):
            t += 0.1
            stage.observe(replace(seen(t, []), ahead=None), t, 1.5, (1.0, 0.0))
        assert stage.point_count > 0 and float(stage.memory.z.max()) < 1.0
        return stage.beside.side_closed(1, FRONTAL_ON.path_half_width_m)

    assert not closed(0.20)
    assert closed(0.02)


def test_a_search_starts_anew_after_the_way_was_clear_and_never_divides_by_zero():
    """A search that tried the right and backed off, then a clear way (a wall 5 m ahead,
    beyond the evade distance): the next hold searches both ways again, with its back-off.
    With ``retreat_speed_m_s = 0`` (no backing at all) a vehicle boxed in at once is
    blocked, not crashed."""
    from beesight.control.types import Phase

    stage = FrontalStage(FRONTAL_ON)
    stage.search.tried, stage.search.offset_m, stage.search.reapproached = {1}, -6.0, True
    t = 0.0
    for _ in range(5):
        t += 0.1
        rf = seen(t, wall(5.0), speed_m_s=1.0)
        stage.observe(rf, t, 1.5, (1.0, 0.0))
        stage.shape(1.0, 0.0, Guard.NORMAL, rf, 0.1)
    s = stage.search
    assert (s.tried, s.offset_m, s.reapproached) == (set(), 0.0, False)

    sides = [(d * (0.55 + 0.03 * i), z) for d in (1, -1) for i in range(3) for z in (0.4, 0.5)]
    stage = FrontalStage(replace(FRONTAL_ON, retreat_speed_m_s=0.0))
    for i in range(30):
        rf = seen(0.1 * (i + 1), wall(1.0) + sides, speed_m_s=0.0)
        stage.observe(rf, 0.1 * (i + 1), 1.5, (0.0, 0.0))
        forward, right, _ = stage.shape(0.0, 0.0, Guard.NORMAL, rf, 0.1)
        assert forward == 0.0 and right == 0.0
    assert stage.phase is Phase.BLOCKED


def test_no_backward_leftover_of_a_retreat_once_it_steps_aside():
    """The stage backs away (RETREATING, -0.5 m/s) and then steps aside with no forward
    speed (EVADING_AHEAD, 0): the controller lets no smoothed leftover of the retreat
    through. It backs only while the stage asks for it: easing back (-0.1) is let through,
    to at most KEEP_BACK_M_S."""
    from beesight.control.held_search import KEEP_BACK_M_S

    cfg = ControlConfig(model="center_flying", frontal=FRONTAL_ON)
    c = AvoidanceController(cfg, build_evaluator(cfg))
    script = [(-0.5, 0.0, Guard.RETREATING)] * 10 + [(0.0, 0.7, Guard.EVADING_AHEAD)] * 5
    script += [(-0.1, 0.25, Guard.REMEASURING)] * 10 + [(-0.5, 0.25, Guard.REMEASURING)] * 10
    out = []
    for i, cmd in enumerate(script):
        c.frontal.shape = lambda *a, cmd=cmd, **k: cmd
        d = c.step(seen(0.1 * i, wall(1.0), speed_m_s=0.0), 0.1 * i, 1.5)
        out.append(d.setpoint.forward_m_s)
    assert min(out[:10]) < -0.3, "the retreat itself goes through"
    assert min(out[10:15]) >= 0.0, out[10:15]
    assert min(out[15:25]) < 0.0 and min(out[15:]) >= -KEEP_BACK_M_S - 1e-9, out[15:]


def test_evading_one_way_it_keeps_to_it_while_a_way_is_there():
    """Evading left of a post, it keeps left when what it measures next makes the right a bin
    nearer (switching each time dithered in front of something coming head-on: `head_on`
    seed 14 flew into its crate); it still goes right when the left closes."""

    def post(lo, hi, z=2.5):
        return [(x, z) for x in np.arange(lo, hi + 1e-6, 0.05)]

    stage = FrontalStage(PROFILE_ONLY)
    t, rights = 0.0, []
    for scene in [post(-0.2, 0.6)] * 3 + [post(-0.6, 0.2)] * 3:
        t += 0.1
        if len(rights) == 3:
            stage.memory.clear()  # what it measures now (a moving thing, measured anew)
        rf = seen(t, scene)
        stage.observe(rf, t, 1.5, (1.0, 0.0))
        _, right, _ = stage.shape(1.0, 0.0, Guard.NORMAL, rf, 0.1)
        rights.append(right)
    assert all(r < 0.0 for r in rights), rights
    # the left closed (a wall there): then the right
    t += 0.1
    stage.memory.clear()
    rf = seen(t, post(-0.6, 0.2) + [(-0.7 - 0.05 * i, 0.6) for i in range(30)])
    stage.observe(rf, t, 1.5, (1.0, 0.0))
    _, right, _ = stage.shape(1.0, 0.0, Guard.NORMAL, rf, 0.1)
    assert right > 0.0, right


def test_few_moving_samples_a_frame_add_up_and_one_now_and_then_does_not():
    """A person 3-4 m off covers one column of the 20 px flow grid: 3 moving samples a frame
    are a mover by the fourth frame; one noisy sample every frame never is; five a frame are
    one on the second, as two frames of five always were."""
    from beesight.control.shaping import Evidence

    def first_frame(samples):
        e = Evidence(5)
        return next((i + 1 for i in range(30) if e(samples)), None)

    assert first_frame(3) == 4
    assert first_frame(1) is None
    assert first_frame(5) == 2


def test_a_mover_beside_walking_toward_the_path_is_counted_as_inward():
    """Hovering, a column of samples right of the image centre's third flows left at 30 px/s
    (a person walking toward the path): counted as moving inward; flowing right (walking
    away: it reads as expansion, the looming cue's), not."""
    column = np.abs(_grid_dx() - 69.5) < 1.0

    def inward(u_px_s):
        return _field(lambda dx, dy: (np.where(column, u_px_s, 0.0), 0.0 * dy), (0.0, 0.0, 0.0))

    toward, away = inward(-30.0), inward(30.0)
    assert toward.moving_inward >= 3 and toward.moving_ahead == 0, toward.moving_inward
    assert away.moving_inward == 0, away.moving_inward


def _grid_dx():
    xs = np.mgrid[9.5:200:20, 9.5:320:20][1].ravel()
    return xs - 160.0


def _hovered(cfg, surfaces):
    """A stage that has seen ``surfaces`` [(right m, forward m), ...] for three frames while
    hovering; with its last frame."""
    stage = FrontalStage(cfg)
    t = 0.0
    for _ in range(3):
        t += 0.1
        rf = seen(t, surfaces, speed_m_s=0.0)
        stage.observe(rf, t, 1.5, (0.0, 0.0))
    return stage, rf
