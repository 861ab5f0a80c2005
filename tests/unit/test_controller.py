"""From RegionFlow to a bounded, shaped body-frame velocity setpoint."""

import math
from dataclasses import replace

import numpy as np
import pytest

from beesight.control.config import (
    ControlConfig,
    FrontalConfig,
    LowConfidenceConfig,
    NearnessConfig,
    SetpointConfig,
)
from beesight.control.controller import AvoidanceController, build_evaluator
from beesight.control.features import feature_vector
from beesight.control.shaping import altitude_down_m_s, slew
from beesight.control.types import Guard
from beesight.vision.ahead import AheadPoints
from beesight.vision.translation import CameraVelocity
from beesight.vision.types import RegionFlow, RegionStats

MODELS = ("center_flying", "center_flying_speed", "turn_at_threshold")


def region(scaled, confidence=1.0):
    return RegionStats(scaled * 20, scaled, 0.0, 1.0, 10.0, confidence, 40)


def flow(left, right, middle=1.0, t=1.0, conf=(1.0, 1.0, 1.0)):
    return RegionFlow(
        region(left, conf[0]), region(middle, conf[1]), region(right, conf[2]), t, 0.1, True
    )


@pytest.fixture(scope="module", params=MODELS)
def make(request):
    cfg = ControlConfig(model=request.param)
    evaluator = build_evaluator(cfg)

    def factory(**changes):
        c = replace(cfg, **changes) if changes else cfg
        return AvoidanceController(c, evaluator)

    factory.model = request.param
    return factory


def settle(ctrl, rf, steps=30, height_m=None):
    """Feed the same flow at 10 Hz until slew limits have caught up."""
    d = None
    for i in range(steps):
        d = ctrl.step(replace(rf, timestamp_s=0.1 * i), 0.1 * i, height_m)
    return d


def test_more_flow_on_the_left_sidesteps_right_and_mirror(make):
    right = settle(make(), flow(9.0, 1.0)).setpoint
    left = settle(make(), flow(1.0, 9.0)).setpoint
    assert right.right_m_s > 0.2 and left.right_m_s < -0.2
    assert right.right_m_s == pytest.approx(-left.right_m_s, abs=1e-6)
    assert right.yaw_rate_rad_s == 0.0 and left.yaw_rate_rad_s == 0.0


def test_symmetric_flow_gives_no_sidestep(make):
    for level in (1.0, 5.0, 9.0):
        assert settle(make(), flow(level, level)).setpoint.right_m_s == pytest.approx(0, abs=1e-6)


@pytest.mark.parametrize("model", ["center_flying_speed", "turn_at_threshold"])
def test_both_sides_high_is_slower_than_both_low(model):
    cfg = ControlConfig(model=model)
    evaluator = build_evaluator(cfg)
    slow = settle(AvoidanceController(cfg, evaluator), flow(9.0, 9.0)).setpoint.forward_m_s
    fast = settle(AvoidanceController(cfg, evaluator), flow(0.5, 0.5)).setpoint.forward_m_s
    assert slow < 0.5 * fast and fast > 0.8


def test_center_flying_cruises_at_the_configured_speed():
    cfg = ControlConfig(model="center_flying")
    d = settle(AvoidanceController(cfg, build_evaluator(cfg)), flow(9.0, 9.0))
    assert d.setpoint.forward_m_s == pytest.approx(cfg.cruise_speed * 1.5)


def test_velocities_are_bounded_whatever_the_weights(make):
    cfg = ControlConfig(
        setpoint=SetpointConfig(
            lateral_weight_m_s=20.0,
            forward_weight_m_s=20.0,
            max_forward_m_s=0.7,
            max_lateral_m_s=0.4,
        )
    )
    ctrl = AvoidanceController(cfg, make().evaluator)
    d = settle(ctrl, flow(10.0, 0.0))
    assert 0 <= d.setpoint.forward_m_s <= 0.7 and abs(d.setpoint.right_m_s) <= 0.4
    assert d.setpoint.right_m_s == pytest.approx(0.4)


def test_slew_limits_the_change_per_step(make):
    ctrl = make()
    sp = ControlConfig().setpoint
    prev = ctrl.step(flow(1.0, 1.0, t=0.0), 0.0).setpoint
    d = ctrl.step(flow(10.0, 0.0, t=0.1), 0.1).setpoint
    assert abs(d.right_m_s - prev.right_m_s) <= sp.max_lateral_accel_m_s2 * 0.1 + 1e-9
    assert abs(d.forward_m_s - prev.forward_m_s) <= sp.max_forward_accel_m_s2 * 0.1 + 1e-9


def test_low_pass_smooths_a_step(make):
    base = make()
    smooth = make(setpoint=replace(ControlConfig().setpoint, lowpass_time_constant_s=1.0))
    for c in (base, smooth):
        c.step(flow(1.0, 1.0, t=0.0), 0.0)
    assert abs(smooth.step(flow(10, 0, t=0.1), 0.1).setpoint.right_m_s) < abs(
        base.step(flow(10, 0, t=0.1), 0.1).setpoint.right_m_s
    )


def test_uniform_wall_is_not_far_away(make):
    """No flow and no texture anywhere: the fuzzy rules alone would say 'all clear, fast';
    the low-confidence policy holds instead."""
    blind = flow(0.0, 0.0, middle=0.0, conf=(0.0, 0.0, 0.0))
    d = settle(make(), blind)
    assert d.guard is Guard.BLIND_FRAME
    assert d.setpoint.forward_m_s == 0.0 and d.setpoint.right_m_s == 0.0


def test_one_blind_side_crawls_and_never_moves_towards_it(make):
    # left is blind (reads 0 flow), right has flow: the rules would sidestep left
    d = settle(make(), flow(0.0, 9.0, conf=(0.0, 1.0, 1.0)))
    assert d.guard is Guard.BLIND_LEFT
    assert d.setpoint.right_m_s >= 0.0
    assert d.setpoint.forward_m_s <= LowConfidenceConfig().crawl_m_s + 1e-9
    d = settle(make(), flow(9.0, 0.0, conf=(1.0, 1.0, 0.0)))
    assert d.guard is Guard.BLIND_RIGHT and d.setpoint.right_m_s <= 0.0


def test_both_sides_blind_holds_or_crawls_as_configured(make):
    blind_sides = flow(0.0, 0.0, conf=(0.0, 1.0, 0.0))
    d = settle(make(), blind_sides)
    assert d.guard is Guard.BLIND_SIDES and d.setpoint.forward_m_s == 0.0
    crawl = make(low_confidence=LowConfidenceConfig(both_sides_action="crawl"))
    d = settle(crawl, blind_sides)
    assert d.setpoint.forward_m_s == pytest.approx(LowConfidenceConfig().crawl_m_s)
    assert d.setpoint.right_m_s == 0.0


def test_blind_ahead_crawls(make):
    d = settle(make(), flow(2.0, 2.0, conf=(1.0, 0.0, 1.0)))
    assert d.guard is Guard.BLIND_AHEAD
    assert d.setpoint.forward_m_s <= LowConfidenceConfig().crawl_m_s + 1e-9


def test_no_flow_yet_is_a_stop(make):
    d = make().step(None, 0.0)
    assert d.guard is Guard.NO_FLOW_YET and d.setpoint.forward_m_s == 0.0 and d.fuzzy is None


def test_altitude_hold_climbs_when_low_and_is_bounded():
    cfg = ControlConfig().altitude
    assert altitude_down_m_s(1.0, cfg) == pytest.approx(-0.5)  # 0.5 m low: climb (down < 0)
    assert altitude_down_m_s(1.6, cfg) == pytest.approx(0.1)
    assert altitude_down_m_s(50.0, cfg) == pytest.approx(cfg.max_vertical_m_s)
    assert altitude_down_m_s(None, cfg) == 0.0
    assert altitude_down_m_s(1.0, replace(cfg, enabled=False)) == 0.0


def test_slew_helper():
    assert slew(0.0, 1.0, 2.0, 0.1) == pytest.approx(0.2)
    assert slew(0.0, -1.0, 2.0, 0.1) == pytest.approx(-0.2)
    assert slew(0.0, 0.1, 2.0, 0.1) == pytest.approx(0.1)


def test_near_inputs_read_flow_at_the_reference_speed():
    """Flow is speed x nearness: near_* keep a close wall 'high' when the vehicle has slowed."""
    near = feature_vector(("left", "near_left"), NearnessConfig(0.9, 0.3))
    at_cruise = RegionFlow(region(6.0), region(1.0), region(1.0), 0.0, 0.1, True, 0.9)
    slowed = RegionFlow(region(2.0), region(0.3), region(0.3), 0.0, 0.1, True, 0.3)
    unknown = RegionFlow(region(2.0), region(0.3), region(0.3), 0.0, 0.1, True, None)
    assert near(at_cruise) == (6.0, 6.0)
    assert near(slowed) == pytest.approx((2.0, 6.0))
    assert near(unknown) == (2.0, 2.0)


def seen(t, surfaces, speed_m_s=1.0, right_m_s=0.0, left=2.0, right=2.0):
    """A frame seen moving at ``speed_m_s`` (and ``right_m_s``) with surface points at
    ``surfaces`` [(right m, forward m), ...], each seen in three rows (as a post or a wall)."""
    pts = [(xr, z) for xr, z in surfaces for _ in range(3)]
    xr = np.array([p[0] for p in pts], np.float32)
    z = np.array([p[1] for p in pts], np.float32)
    rows = np.tile(np.array([-0.3, -0.1, 0.2], np.float32), len(surfaces))
    ahead = AheadPoints(
        x=xr / z,
        y=rows / z,
        rho_per_m=1.0 / z,
        sigma_per_m=np.full(z.size, 0.02, np.float32),
        velocity=CameraVelocity(speed_m_s, right_m_s, 0.0),
        timestamp_s=t,
    )
    return replace(flow(left, right, t=t), forward_m_s=speed_m_s, ahead=ahead)


def wall(distance_m, half_width_m=4.0):
    return [(x, distance_m) for x in np.arange(-half_width_m, half_width_m + 1e-6, 0.1)]


FRONTAL_ON = FrontalConfig(enabled=True)
# the stage's own rules, in synthetic scenes that show only their surfaces: nothing beside the
# vehicle is ever seen, so the map (tests/unit/test_obstacle_map.py) would close every side
PROFILE_ONLY = FrontalConfig(enabled=True, map_enabled=False)


def test_frontal_stage_brakes_and_stops_short_of_a_wall():
    # a wall without end (it moves with the vehicle): searched 1.5 m each way, then blocked
    cfg = ControlConfig(
        model="turn_at_threshold", frontal=replace(PROFILE_ONLY, remeasure_max_m=1.5)
    )
    c = AvoidanceController(cfg, build_evaluator(cfg))
    assert c.step(seen(0.0, [], 1.0), 0.0, 1.5).guard is Guard.NORMAL
    ahead, speed, t, commands = 6.0, 1.0, 0.0, []
    while t < 30.0:
        t += 0.1
        d = c.step(seen(t, wall(ahead), max(speed, 0.0)), t, 1.5)
        commands.append((ahead, d))
        speed = d.setpoint.forward_m_s  # the vehicle does as commanded
        ahead -= speed * 0.1
    assert ahead > 0.8, "stopped about the stop distance (1 m) short"
    assert d.setpoint.forward_m_s == 0.0 and d.guard is Guard.BLOCKED_AHEAD, "boxed in"
    guards = [x.guard for _, x in commands]
    assert Guard.BRAKING_AHEAD in guards and Guard.REMEASURING in guards
    # re-measured both ways (a slow sidestep each side), then blocked: never forward
    sides = {
        math.copysign(1, x.setpoint.right_m_s) for _, x in commands if x.guard is Guard.REMEASURING
    }
    assert sides == {1.0, -1.0}

    def cap(a):  # reacting 0.5 s, then braking at 1 m/s2, stops 1 m short
        return -0.5 + math.sqrt(0.25 + 2.0 * max(0.0, a - 1.0))

    assert all(x.setpoint.forward_m_s <= cap(a) + 0.05 for a, x in commands)


def test_a_post_ahead_is_sidestepped_away_from_where_it_is():
    cfg = ControlConfig(model="center_flying", frontal=PROFILE_ONLY)
    c = AvoidanceController(cfg, build_evaluator(cfg))
    post = [(0.2, 2.5), (0.3, 2.5)]  # a 0.2 m post, slightly right of the path, 2.5 m ahead
    for i in range(4):
        d = c.step(seen(0.1 * i, post), 0.1 * i, 1.5)
    assert d.guard is Guard.EVADING_AHEAD and d.setpoint.right_m_s < -0.2, d
    mirrored = AvoidanceController(cfg, build_evaluator(cfg))
    for i in range(4):
        d = mirrored.step(seen(0.1 * i, [(-x, z) for x, z in post]), 0.1 * i, 1.5)
    assert d.setpoint.right_m_s > 0.2


def test_one_mis_track_neither_stops_nor_swerves():
    cfg = ControlConfig(model="center_flying", frontal=FRONTAL_ON)
    c = AvoidanceController(cfg, build_evaluator(cfg))
    for i in range(5):
        d = c.step(seen(0.1 * i, [(0.0, 1.2)] if i == 2 else []), 0.1 * i, 1.5)
    assert d.guard is Guard.NORMAL and d.setpoint.forward_m_s > 0.5


def test_the_ground_is_not_ahead():
    """Samples below the horizon whose depth is the ground's along their ray are dropped."""
    cfg = ControlConfig(model="center_flying", frontal=FRONTAL_ON)
    c = AvoidanceController(cfg, build_evaluator(cfg))
    for i in range(5):
        y = np.array([0.3, 0.4, 0.5, 0.6], np.float32)  # rows below the horizon
        rho = y / 1.5  # the ground 1.5 m below
        ground = AheadPoints(
            x=np.zeros(4, np.float32),
            y=y,
            rho_per_m=rho,
            sigma_per_m=np.full(4, 0.02, np.float32),
            velocity=CameraVelocity(1.0, 0.0, 0.0),
            timestamp_s=0.1 * i,
        )
        d = c.step(replace(flow(2.0, 2.0, t=0.1 * i), forward_m_s=1.0, ahead=ground), 0.1 * i, 1.5)
    assert d.guard is Guard.NORMAL and c.frontal.ahead_m == math.inf


def test_frontal_brake_can_be_switched_off():
    cfg = replace(ControlConfig(model="center_flying"), frontal=FrontalConfig(enabled=False))
    c = AvoidanceController(cfg, build_evaluator(cfg))
    for i in range(3):
        d = c.step(seen(0.1 * i, wall(0.8), 0.9), 0.1 * i, 1.5)
    assert d.guard is Guard.NORMAL and d.setpoint.forward_m_s > 0.0


def test_an_evasion_never_picks_a_blind_side_but_takes_the_other():
    from beesight.control.depth_profile import DepthProfile

    cfg = FRONTAL_ON
    # a post 2 m ahead, slightly right: the nearest clear way is to the left
    x = np.array([0.0, 0.1, 0.2] * 3, np.float32)
    z = np.full(x.size, 2.0, np.float32)
    profile = DepthProfile.of(x, z)
    assert profile.gap(cfg, 1, profile) < 0.0
    # the left cannot be seen: the way is looked for on the right instead (before, the
    # evasion was dropped and the vehicle stopped in front of what was coming)
    right = profile.gap(cfg, 1, profile, frozenset({-1}))
    assert right is not None and right > 0.0
    assert profile.gap(cfg, 1, profile, frozenset({-1, 1})) is None


def test_held_by_something_that_moved_it_measures_again_once_it_is_quiet():
    from beesight.control.frontal import FrontalStage
    from beesight.control.types import Phase

    stage = FrontalStage(FRONTAL_ON)

    def frame(t, moving):
        rf = seen(t, wall(0.9), speed_m_s=0.0)
        ahead = replace(rf.ahead, moving_right=8 if moving else 0)
        return replace(rf, ahead=ahead)

    t = 0.0
    for _ in range(5):  # something moving past on the right while the vehicle is held
        t += 0.1
        stage.observe(frame(t, True), t, 1.5, (0.0, 0.0))
    assert stage.moving_side == 1
    stage.phase = Phase.BLOCKED  # boxed in, as the re-measuring ended
    for _ in range(15):  # quiet for 1.5 s: still held
        t += 0.1
        stage.observe(frame(t, False), t, 1.5, (0.0, 0.0))
        assert stage.phase is Phase.BLOCKED
    for _ in range(6):  # quiet for 2 s: what it remembered is forgotten and measured again
        t += 0.1
        stage.observe(frame(t, False), t, 1.5, (0.0, 0.0))
    assert stage.phase is not Phase.BLOCKED


def test_a_static_box_stays_blocked():
    from beesight.control.frontal import FrontalStage
    from beesight.control.types import Phase

    stage = FrontalStage(FRONTAL_ON)
    stage.phase = Phase.BLOCKED
    for i in range(60):
        stage.observe(seen(0.1 * i, wall(0.9), speed_m_s=0.0), 0.1 * i, 1.5, (0.0, 0.0))
    assert stage.phase is Phase.BLOCKED


def test_no_return_toward_a_side_where_something_is_beside():
    from beesight.control.frontal import FrontalStage
    from beesight.control.types import Phase

    stage = FrontalStage(FRONTAL_ON)
    stage.off_track_m = 1.0  # stepped 1 m right of the track: the way back is to the left
    stage.observe(seen(0.0, [], speed_m_s=1.0), 0.0, 1.5, (1.0, 0.0))
    assert stage._return(0.0, Guard.NORMAL) < 0.0 and stage.phase is Phase.RETURNING
    # something 0.2 m ahead, 0.8 m left (leaving the view, as a wall's end does): no return
    stage.observe(seen(0.1, [(-0.8, 0.2)] * 3, speed_m_s=1.0), 0.1, 1.5, (1.0, 0.0))
    assert stage._return(0.0, Guard.NORMAL) == 0.0 and stage.phase is Phase.CLEAR
