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
    from types import SimpleNamespace

    from beesight.control.config import FrontalConfig
    from beesight.control.map_check import MapCheck
    from beesight.vision.translation import CameraVelocity

    check = MapCheck(FrontalConfig(lane_keep_s=2.0))

    def reach(rate, forward_m_s=0.0):
        ahead = SimpleNamespace(
            velocity=CameraVelocity(forward_m_s, 0.0, 0.0),
            moving_tan=np.array([-0.8], np.float32),
            moving_tan_rate_s=np.array([rate], np.float32),
        )
        return float(check._reach(ahead, 4.0)[0][0])

    assert reach(-0.1) == pytest.approx(-0.2, abs=1e-6)
    across = 0.8 + (check.cfg.path_half_width_m + 0.4) / 4.0
    assert reach(0.1) == pytest.approx(across, abs=1e-6)
    assert reach(-0.2, forward_m_s=1.0) == pytest.approx(0.0, abs=1e-6)
