"""The looming cue (vision.ahead._looming_s): time to contact of what expands in the middle
of the view, fitted per tile; what shifts the flow (a sidestep's parallax, a door sliding
across) or tracking noise while hovering does not loom, and something coming does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from beesight.vision.translation import CameraVelocity


def _field(flow_of, velocity, valid=None):
    """Flow on the 320x200 grid (90 deg), ``flow_of(dx, dy)`` px/s at each sample's offset
    from the principal point (``valid``: tracked, default all); the ahead points the
    vehicle's ``velocity`` measures."""
    from beesight.vision.ahead import surface_points
    from beesight.vision.types import CameraIntrinsics, FlowField

    k = CameraIntrinsics.from_hfov(320, 200, 90.0)
    ys, xs = np.mgrid[9.5:200:20, 9.5:320:20]
    pts = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float32)
    dx, dy = pts[:, 0] - k.cx_px, pts[:, 1] - k.cy_px
    flow = np.stack(flow_of(dx, dy), 1).astype(np.float32)
    valid = np.ones(len(pts), bool) if valid is None else valid
    field = FlowField(pts, flow, valid, 0.1, 1.0, (200, 320))
    return surface_points(field, k, CameraVelocity(*velocity))


def test_a_sidestep_along_a_wall_does_not_loom_and_something_coming_still_does():
    """Sliding right at 0.7 m/s along a wall 1 m ahead shifts the whole image left (160
    px/m * 0.7 m/s): a per-sample expansion read that as 0.2 s to contact on the side the
    flow points outward (the false cue that kept a vehicle sliding); the flow the sidestep
    does not explain expands nowhere. An object 2 s from contact expanding in the centre
    reads about 2 s, hovering or sidestepping."""
    f, tc = 160.0, 2.0
    slide = _field(lambda dx, dy: (np.full_like(dx, -f * 0.7 / 1.0), 0.0 * dy), (0.0, 0.7, 0.0))
    assert math.isinf(slide.looming_s), slide.looming_s
    hover = _field(lambda dx, dy: (dx / tc, dy / tc), (0.0, 0.0, 0.0))
    assert 1.5 < hover.looming_s < 2.5, hover.looming_s
    both = _field(lambda dx, dy: (dx / tc - f * 0.7, dy / tc), (0.0, 0.7, 0.0))
    assert 1.5 < both.looming_s < 2.5, both.looming_s


@pytest.mark.parametrize("seed", range(20))
def test_hovering_tracking_noise_and_a_door_sliding_across_do_not_loom(seed):
    """Hovering in a static scene, the flow is tracking noise (0.3 px a frame, 3 px/s): the
    second-largest per-sample expansion read 1-7 s to contact from it (the hover of
    ``dynamic``, escapes from nothing); a door sliding across the left of the centre at
    25 px/s steps the flow at its edge horizontally only. Neither reads nearer than the
    evade time; the same noise over an object 2 s from contact still reads about 2 s."""
    rng = np.random.default_rng(seed)

    def noise(dx):
        return rng.normal(0.0, 3.0, dx.shape)

    still = _field(lambda dx, dy: (noise(dx), noise(dy)), (0.0, 0.0, 0.0))
    assert still.looming_s > 3.0, still.looming_s
    door = _field(lambda dx, dy: (np.where(dx < -10, 25.0, 0.0) + noise(dx), noise(dy)), (0,) * 3)
    assert door.looming_s > 3.0, door.looming_s
    coming = _field(lambda dx, dy: (dx / 2.0 + noise(dx), dy / 2.0 + noise(dy)), (0,) * 3)
    assert 1.5 < coming.looming_s < 2.5, coming.looming_s


@pytest.mark.parametrize("seed", range(5))
def test_something_coming_that_fills_part_of_a_tile_reads_its_own_time_to_contact(seed):
    """A crate 2 s from contact coming at a hovering vehicle covers part of the middle tile
    (80 x 120 px: 1 m wide at 2 m), the static scene around it flows by the tracking noise
    only: the fit is over the samples that flow, so the static samples do not dilute it (over
    the whole tile it read about twice as far: the crate of ``dynamic`` at 5-8 s when it was
    2-3 s away, and a hovering vehicle was hit)."""
    rng = np.random.default_rng(seed)

    def crate(dx, dy):
        on = (np.abs(dx) < 40.0) & (np.abs(dy - 20.0) < 60.0)
        u = np.where(on, dx / 2.0, 0.0) + rng.normal(0.0, 3.0, dx.shape)
        v = np.where(on, (dy - 20.0) / 2.0, 0.0) + rng.normal(0.0, 3.0, dy.shape)
        return u, v

    coming = _field(crate, (0.0, 0.0, 0.0))
    assert 1.5 < coming.looming_s < 3.0, coming.looming_s
