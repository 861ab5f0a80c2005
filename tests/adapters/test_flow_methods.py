"""Each flow method against known motion of photographic texture."""

from dataclasses import replace

import numpy as np
import pytest

from beesight.sitl.render.synthetic import PHOTO_TEXTURES, expand, expansion_flow_px, translate
from beesight.vision.config import FlowConfig, PreprocessConfig, VisionConfig
from beesight.vision.flow import METHOD_NAMES, make_flow_method
from beesight.vision.pipeline import VisionPipeline
from beesight.vision.preprocess import Preprocessor
from beesight.vision.types import CameraIntrinsics, Frame

PRE = Preprocessor(PreprocessConfig())
MARGIN_PX = 16

# mean end-point error bounds (px), per method: (sub-pixel, multi-pixel, looming)
EPE_BOUNDS = {
    "lucas_kanade": (0.4, 0.35, 0.4),
    "horn_schunck": (0.5, 0.5, 0.6),
    "farneback": (0.3, 0.2, 0.35),
    "dis": (0.4, 0.6, 0.55),
}
SHIFTS = {"sub-pixel": [(0.4, 0.2), (-0.3, 0.45)], "multi-pixel": [(2.5, 1.0), (5.0, -3.0)]}


def _interior(disp, shape_hw):
    h, w = shape_hw
    p = disp.points_xy_px
    return (
        disp.valid
        & (p[:, 0] > MARGIN_PX)
        & (p[:, 0] < w - MARGIN_PX)
        & (p[:, 1] > MARGIN_PX)
        & (p[:, 1] < h - MARGIN_PX)
    )


def _method(name):
    return make_flow_method(replace(FlowConfig(), method=name))


@pytest.mark.parametrize("texture", PHOTO_TEXTURES)
@pytest.mark.parametrize("method", METHOD_NAMES)
@pytest.mark.parametrize("kind", ["sub-pixel", "multi-pixel"])
def test_translation_end_point_error(textures, method, texture, kind):
    bound = EPE_BOUNDS[method][0 if kind == "sub-pixel" else 1]
    tex = textures[texture]
    flow = _method(method)
    for dx, dy in SHIFTS[kind]:
        disp = flow.displacement(PRE(tex).enhanced, PRE(translate(tex, dx, dy)).enhanced)
        inner = _interior(disp, tex.shape)
        assert inner.mean() > 0.5, "most interior samples must be tracked"
        epe = np.linalg.norm(disp.disp_px[inner] - np.float32([dx, dy]), axis=1).mean()
        assert epe < bound, f"{method} on {texture}, shift ({dx}, {dy}): EPE {epe:.3f} px"


@pytest.mark.parametrize("texture", PHOTO_TEXTURES)
@pytest.mark.parametrize("method", METHOD_NAMES)
def test_looming_end_point_error(textures, method, texture):
    tex = textures[texture]
    centre = (159.5, 99.5)
    disp = _method(method).displacement(PRE(tex).enhanced, PRE(expand(tex, 1.04, centre)).enhanced)
    inner = _interior(disp, tex.shape)
    truth = expansion_flow_px(disp.points_xy_px[inner], 1.04, centre)
    epe = np.linalg.norm(disp.disp_px[inner] - truth, axis=1).mean()
    assert epe < EPE_BOUNDS[method][2], f"{method} on {texture}: looming EPE {epe:.3f} px"


def _regions(method, a, b, dt_s=0.1):
    cfg = VisionConfig()
    cfg = replace(cfg, flow=replace(cfg.flow, method=method))
    pipe = VisionPipeline(cfg, CameraIntrinsics.from_hfov(320, 200, 90.0))
    assert pipe.process(Frame(a, 0.0)) is None
    return pipe.process(Frame(b, dt_s))


@pytest.mark.parametrize("method", METHOD_NAMES)
def test_looming_gives_outward_side_flow_and_quiet_middle(textures, method):
    tex = textures["gravel"]
    rf = _regions(method, tex, expand(tex, 1.04, (159.5, 99.5)))
    assert rf.left.flow_x_px_s < 0 < rf.right.flow_x_px_s, "sides expand outwards"
    assert rf.left.magnitude_px_s > 1.5 * rf.middle.magnitude_px_s
    assert rf.right.magnitude_px_s > 1.5 * rf.middle.magnitude_px_s
    assert rf.left.magnitude_px_s == pytest.approx(rf.right.magnitude_px_s, rel=0.2)


@pytest.mark.parametrize("method", METHOD_NAMES)
def test_nearer_left_side_reads_more_flow_on_the_left(textures, method):
    """Expansion about a point right of centre: the left of the image moves fastest, as when
    the left wall is nearer."""
    tex = textures["grass"]
    rf = _regions(method, tex, expand(tex, 1.04, (260.0, 99.5)))
    assert rf.left.magnitude_px_s > rf.middle.magnitude_px_s > rf.right.magnitude_px_s
    assert rf.left.flow_x_px_s < 0


@pytest.mark.parametrize("method", METHOD_NAMES)
def test_flow_is_reported_in_px_per_second_from_timestamps(textures, method):
    tex = textures["gravel"]
    moved = translate(tex, 2.0, 0.0)
    fast = _regions(method, tex, moved, dt_s=0.1)
    slow = _regions(method, tex, moved, dt_s=0.2)
    assert fast.middle.magnitude_px_s == pytest.approx(20.0, rel=0.15)
    assert slow.middle.magnitude_px_s == pytest.approx(fast.middle.magnitude_px_s / 2, rel=1e-5)
    assert fast.dt_s == pytest.approx(0.1) and slow.dt_s == pytest.approx(0.2)


def test_lucas_kanade_forward_backward_check_drops_occluded_tracks(textures):
    """Where the second image shows unrelated content the round trip fails and the tracks
    are marked invalid, while the rest stay valid."""
    tex = textures["brick"]
    other = textures["gravel"]
    moved = translate(tex, 1.5, 0.0)
    moved[:, 220:] = other[:, 220:]
    disp = _method("lucas_kanade").displacement(PRE(tex).enhanced, PRE(moved).enhanced)
    x = disp.points_xy_px[:, 0]
    assert disp.valid[(x > 240)].mean() < 0.3
    assert disp.valid[(x > 16) & (x < 180)].mean() > 0.75
