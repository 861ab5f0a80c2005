"""Derotation: rotation of the camera reads as rotation, not as nearness."""

from dataclasses import replace

import numpy as np
import pytest

from beesight.config.errors import RatesError
from beesight.sitl.render.synthetic import rotate_camera
from beesight.vision.config import VisionConfig
from beesight.vision.derotation import rotational_flow_px_s
from beesight.vision.flow import METHOD_NAMES
from beesight.vision.flow.base import grid_points
from beesight.vision.pipeline import VisionPipeline
from beesight.vision.types import BodyRates, CameraIntrinsics, Frame

K = CameraIntrinsics.from_hfov(320, 200, 90.0)


def test_small_rotation_matches_the_instantaneous_field():
    """Independent check against Longuet-Higgins & Prazdny's formula for small angles."""
    rates = BodyRates(0.4, -0.3, 0.7)
    pts = grid_points((200, 320), 25)
    got = rotational_flow_px_s(pts, K, rates, 1e-3)
    x = (pts[:, 0] - K.cx_px) / K.fx_px
    y = (pts[:, 1] - K.cy_px) / K.fy_px
    wx, wy, wz = rates.pitch_rad_s, rates.yaw_rad_s, rates.roll_rad_s
    u = K.fx_px * (x * y * wx - (1 + x * x) * wy + y * wz)
    v = K.fy_px * ((1 + y * y) * wx - x * y * wy - x * wz)
    np.testing.assert_allclose(got, np.stack([u, v], 1), rtol=5e-3, atol=0.3)


def test_yaw_right_moves_the_scene_left():
    flow = rotational_flow_px_s(np.float32([[159.5, 99.5]]), K, BodyRates(0, 0, 0.5), 0.1)
    assert flow[0, 0] < 0 and abs(flow[0, 1]) < 1e-3
    pitch_up = rotational_flow_px_s(np.float32([[159.5, 99.5]]), K, BodyRates(0, 0.5, 0), 0.1)
    assert pitch_up[0, 1] > 0


@pytest.mark.parametrize("method", METHOD_NAMES)
def test_pure_rotation_gives_near_zero_derotated_flow(textures, method):
    rates = BodyRates(roll_rad_s=0.2, pitch_rad_s=0.15, yaw_rad_s=0.3)
    tex = textures["gravel"]
    turned = rotate_camera(tex, K, rates, 0.1)
    cfg = VisionConfig()
    cfg = replace(cfg, flow=replace(cfg.flow, method=method))

    def run(enabled):
        c = replace(cfg, derotation=replace(cfg.derotation, enabled=enabled))
        pipe = VisionPipeline(c, K)
        pipe.process(Frame(tex, 0.0), rates)
        return pipe.process(Frame(turned, 0.1), rates)

    raw, derot = run(False), run(True)
    assert not raw.derotated and derot.derotated
    for side in ("left", "middle", "right"):
        r, d = getattr(raw, side), getattr(derot, side)
        assert r.magnitude_px_s > 50.0, "rotation alone reads as a lot of flow"
        assert d.magnitude_px_s < 0.1 * r.magnitude_px_s, f"{side}: {d} vs {r}"


def test_nan_rates_are_refused_and_the_stream_survives(textures):
    pipe = VisionPipeline(VisionConfig(), K)
    tex = textures["grass"]
    pipe.process(Frame(tex, 0.0), BodyRates(0, 0, 0))
    with pytest.raises(RatesError, match="yaw_rad_s"):
        pipe.process(Frame(tex, 0.1), BodyRates(0, 0, float("nan")))
    assert pipe.process(Frame(tex, 0.2), BodyRates(0, 0, 0)) is not None
