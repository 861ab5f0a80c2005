"""Movers (vision.ahead): what moves as no static surface does is one object's coherent
motion, not the scatter of a textureless sky (its lane in the map: test_obstacle_map)."""

from __future__ import annotations

import numpy as np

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
    their lanes closed the path right ahead for 14 s. Of 50 such frames, at most 5 have any
    moving sample (every one did, before movers had to move alike with their neighbours)."""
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
