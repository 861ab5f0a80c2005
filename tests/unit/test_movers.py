"""Movers (vision.ahead): what moves as no static surface does is one object's coherent
motion, not the scatter of a textureless sky (its lane in the map: test_obstacle_map)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.unit.test_looming import _field


def _sky(rng):
    """Hovering under a uniform sky: equalised sensor noise gives the tracker flows of
    30-150 px/s every way from sample to sample; its checks pass a third of them."""

    def flow(dx, dy):
        speed = rng.uniform(30.0, 150.0, dx.shape)
        angle = rng.uniform(0.0, 2 * np.pi, dx.shape)
        up = dy < -40.0
        return np.where(up, speed * np.cos(angle), 0.0), np.where(up, speed * np.sin(angle), 0.0)

    return flow, rng.random(160) < 1.0 / 3.0


def test_the_scattered_flow_of_a_textureless_sky_is_not_a_mover():
    """Seen in ``dynamic``: the scattered sky samples above a sliding wall were movers, and
    their lanes closed the path right ahead for 14 s. Of 50 such frames, at most 5 place any
    sample as a mover for the map (every one did, before a mover's samples had to move alike
    with their neighbours)."""
    rng = np.random.default_rng(0)
    frames = []
    for _ in range(50):
        flow, valid = _sky(rng)
        frames.append(_field(flow, (0.0, 0.0, 0.0), valid).moving_tan.size)
    assert sum(n > 0 for n in frames) <= 5, frames


def test_a_column_moving_alike_beside_the_sky_is_still_a_mover():
    """A person 3-4 m off (one column of the grid, walking toward the path at 30 px/s)
    under the same sky: a mover, moving inward, placed at their column."""
    rng = np.random.default_rng(1)
    for _ in range(10):
        sky, valid = _sky(rng)

        def flow(dx, dy, sky=sky):
            u, v = sky(dx, dy)
            person = (np.abs(dx - 69.5) < 1.0) & (dy > -40.0)
            return np.where(person, -30.0, u), np.where(person, 0.0, v)

        person_dx = (np.abs(_grid_dx() - 69.5) < 1.0) & (_grid_dy() > -40.0)
        seen = _field(flow, (0.0, 0.0, 0.0), valid | person_dx)
        assert seen.moving_inward >= 3, seen.moving_inward
        near = np.abs(seen.moving_tan - 69.5 / 160.0) < 0.05
        assert near.mean() >= 0.8, seen.moving_tan


def _grid_dx():
    return np.mgrid[9.5:200:20, 9.5:320:20][1].ravel() - 160.0


def _grid_dy():
    return np.mgrid[9.5:200:20, 9.5:320:20][0].ravel() - 100.0


def test_a_movers_reach_is_its_own_motion_and_one_walking_toward_the_path_crosses_it():
    """The lane's reach (control.map_check): hovering, a mover 0.8 tan left flowing outward at
    0.1 tan/s goes 0.2 tan in the 2 s its lane is kept; flowing inward, at least across the
    path (it will cross there). Flying forward at 1 m/s, a point 4 m deep at tan -0.8 that
    flows as a static one would (-0.2 tan/s) goes nowhere of its own."""
    from beesight.control.config import FrontalConfig
    from beesight.control.map_check import MapCheck
    from beesight.vision.translation import CameraVelocity

    check = MapCheck(FrontalConfig(lane_keep_s=2.0))

    def reach(rate, forward_m_s=0.0):
        velocity = CameraVelocity(forward_m_s, 0.0, 0.0)
        tan, rate = np.array([-0.8], np.float32), np.array([rate], np.float32)
        return float(check._reach(velocity, tan, rate, 4.0)[0][0])

    assert reach(-0.1) == pytest.approx(-0.2, abs=1e-6)
    across = 0.8 + (check.cfg.path_half_width_m + 0.4) / 4.0
    assert reach(0.1) == pytest.approx(across, abs=1e-6)
    assert reach(-0.2, forward_m_s=1.0) == pytest.approx(0.0, abs=1e-6)


def test_two_things_moving_in_one_frame_are_each_placed_at_their_own_depth():
    """Seen in ``dynamic``: a door's lower edge near (y 0.5, within 3 m) on the left and,
    right of the image centre, something far moving the other way (y 0.06: 25 m at 1.5 m
    height) in one frame: the far one took the door's depth, and its lane closed the path
    2 m ahead. Each group of samples moving alike has its own lowest part: the far one is
    too far to place."""
    from beesight.control.config import FrontalConfig
    from beesight.control.map_check import MapCheck

    def flow(dx, dy):
        door = (dx < -60.0) & (dx > -140.0) & (dy > 0.0)  # left, below the horizon
        far = (dx > 0.0) & (dx < 80.0) & (np.abs(dy - 8.0) < 12.0)
        u = np.where(door, 30.0, np.where(far, -30.0, 0.0))
        return u, np.zeros_like(u)

    seen = _field(flow, (0.0, 0.0, 0.0))
    door = seen.moving_tan < -0.3
    far = seen.moving_tan > 0.0
    assert door.any() and far.any(), seen.moving_tan
    assert seen.moving_low_y[door].min() > 0.4, seen.moving_low_y[door]
    assert seen.moving_low_y[far].max() < 0.15, seen.moving_low_y[far]
    check = MapCheck(FrontalConfig(lookahead_m=6.0))
    movers = check._movers(seen, 1.5)
    assert [round(m[2], 1) for m in movers] == [round(1.5 / seen.moving_low_y[door][0], 1)]


def test_a_door_sliding_back_is_not_read_as_a_near_surface_beside_its_motion():
    """Creeping forward at 0.4 m/s toward a door 2 m ahead sliding left at 0.5 m/s: where
    its motion runs along the expansion (near the horizon) the static model reads it as a
    surface 0.6-0.7 m off (seen in ``dynamic``: the vehicle retreated from such phantoms at
    every approach); beside the samples that show it moving, no surface is placed; the
    far scene around it still is."""
    fx = 160.0

    def flow(dx, dy, v=0.4, door_m_s=-0.5):
        door = (dx > -110.0) & (dx < -10.0)
        z = np.where(door, 2.0, 8.0)
        return dx * v / z + np.where(door, door_m_s * fx / 2.0, 0.0), dy * v / z

    seen = _field(flow, (0.4, 0.0, 0.0))
    assert seen.moving_tan.size, "the door moves"
    door = (seen.x > -110.0 / fx) & (seen.x < -10.0 / fx)
    assert not door.any(), 1.0 / seen.rho_per_m[door]
    assert np.allclose(1.0 / seen.rho_per_m, 8.0, rtol=0.05)
    assert (seen.x < -0.69).any() and (seen.x > 0.3).any()
    # moving toward the path instead (what looks static of it reads farther, not nearer),
    # what looks static beside it stays: the wall just left of it (a person walking into
    # the path is still a surface)
    coming_in = _field(lambda dx, dy: flow(dx, dy, door_m_s=0.5), (0.4, 0.0, 0.0))
    assert coming_in.moving_tan.min() < -0.5, coming_in.moving_tan
    assert (np.abs(coming_in.x + 110.5 / fx) < 0.01).any(), coming_in.x
