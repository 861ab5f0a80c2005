"""The virtual camera: pinhole geometry, depth, determinism, tilt, and flow it produces."""

import math
from dataclasses import replace

import numpy as np
import pytest

from beesight.sitl.config import SimCameraConfig
from beesight.sitl.render.camera import VirtualCamera
from beesight.sitl.render.renderer import INSTALL_HINT, Renderer, RendererError
from beesight.sitl.world.files import builtin_world_names, load_world, parse_world
from beesight.vision.config import CameraConfig, VisionConfig
from beesight.vision.frames import rotation_world_from_body
from beesight.vision.pipeline import VisionPipeline
from beesight.vision.types import BodyRates

K = CameraConfig().intrinsics()
LEVEL = rotation_world_from_body(0.0, 0.0, 0.0)


def _box_world():
    return parse_world(
        {
            "name": "box",
            "materials": {"m": {"texture": "checker"}},
            "boxes": [
                {
                    "center_ne_m": [5.5, 0.0],
                    "size_m": [1.0, 1.0, 1.0],
                    "base_m": 1.0,
                    "material": "m",
                }
            ],
        },
        "box.toml",
    )


def test_box_of_known_size_matches_the_pinhole_model():
    r = Renderer(_box_world(), K)
    out = r.render((0.0, 0.0, -1.5), LEVEL, depth=True)
    mask = out.depth_m < 5.5
    width_px = int(mask[int(round(K.cy_px))].sum())
    # below row 140 the ground itself is nearer than 5.5 m
    height_px = int(mask[:140, int(round(K.cx_px))].sum())
    expected = K.fx_px * 1.0 / 5.0  # 1 m at 5 m
    assert abs(width_px - expected) <= 1.0 and abs(height_px - expected) <= 1.0
    cols = np.flatnonzero(mask[int(round(K.cy_px))])
    assert abs((cols[0] + cols[-1]) / 2 - K.cx_px) <= 1.0, "centred on the optical axis"
    face = out.depth_m[:140][mask[:140]]
    np.testing.assert_allclose(face, 5.0, rtol=0.01)
    assert np.isinf(out.depth_m[0, 0]), "sky has no depth"
    r.release()


def test_same_world_pose_and_time_give_the_same_pixels():
    world = load_world("dynamic")
    a = Renderer(world, K).render((1.0, 0.2, -1.4), rotation_world_from_body(0.05, -0.02, 0.1), 7.5)
    b = Renderer(world, K).render((1.0, 0.2, -1.4), rotation_world_from_body(0.05, -0.02, 0.1), 7.5)
    np.testing.assert_array_equal(a.bgr, b.bgr)
    c = Renderer(world, K).render(
        (1.0, 0.2, -1.4), rotation_world_from_body(0.05, -0.02, 0.1), 20.0
    )
    assert (c.bgr != a.bgr).any(), "moving obstacles move"


def test_every_builtin_world_renders():
    for name in builtin_world_names():
        world = load_world(name)
        r = Renderer(world, K)
        yaw = math.radians(world.start.yaw_deg)
        out = r.render(world.start.position_ned_m, rotation_world_from_body(0, 0, yaw), 1.0)
        assert out.bgr.shape == (200, 320, 3) and out.bgr.dtype == np.uint8
        if name == "dark_room":
            assert out.bgr.mean() < 15
        elif name == "textureless_corridor":
            assert 0.5 < out.bgr.std() < 15, "uniform surfaces, edges by shading only"
        else:
            assert out.bgr.std() > 5, name
        r.release()


def test_roll_tilts_the_horizon():
    flat = parse_world(
        {"name": "flat", "materials": {"g": {"texture": "gravel"}}, "ground": {"material": "g"}},
        "flat.toml",
    )
    r = Renderer(flat, K)

    def horizon_rows(roll_deg):
        d = r.render(
            (0, 0, -1.5), rotation_world_from_body(math.radians(roll_deg), 0, 0), depth=True
        ).depth_m
        first = [int(np.argmax(np.isfinite(d[:, c]))) for c in (20, 300)]
        return first

    left, right = horizon_rows(0.0)
    assert abs(left - right) <= 1
    left, right = horizon_rows(10.0)  # right side down: the scene rises on the right
    assert left - right > 20
    r.release()


def _corridor_flow(east_m, yaw_rate=0.0, derotate=True):
    world = load_world("straight_corridor")
    cam = VirtualCamera(world, CameraConfig(), SimCameraConfig(), np.random.default_rng(0))
    cfg = VisionConfig()
    cfg = replace(cfg, derotation=replace(cfg.derotation, enabled=derotate))
    pipe = VisionPipeline(cfg, K)
    rates = BodyRates(0.0, 0.0, yaw_rate)
    results = []
    for i in range(4):
        t = 0.1 * i
        speed = 0.0 if yaw_rate else 1.0
        f = cam.capture((2.0 + speed * t, east_m, -1.5), 0.0, 0.0, yaw_rate * t, t)
        rf = pipe.process(f, rates)
        if rf is not None:
            results.append(rf)
    cam.release()
    return results[-1]


def test_forward_flight_in_the_corridor_reads_the_walls():
    centre = _corridor_flow(0.0)
    near_left = _corridor_flow(-0.8)
    assert centre.left.scaled == pytest.approx(centre.right.scaled, rel=0.2)
    assert centre.left.scaled > 2 * centre.middle.scaled, "side walls flow, the far end less"
    assert near_left.left.scaled > 1.3 * near_left.right.scaled, "nearer left wall: L > R"
    assert near_left.left.scaled > centre.left.scaled, "side flow grows as the wall nears"
    assert near_left.left.flow_x_px_s < 0 < near_left.right.flow_x_px_s


def test_derotation_of_a_rendered_yaw_in_place():
    raw = _corridor_flow(0.0, yaw_rate=0.5, derotate=False)
    derot = _corridor_flow(0.0, yaw_rate=0.5, derotate=True)
    assert raw.middle.magnitude_px_s > 50
    assert derot.middle.magnitude_px_s < 0.15 * raw.middle.magnitude_px_s
    assert derot.left.magnitude_px_s < 0.2 * raw.left.magnitude_px_s


def test_sensor_noise_is_seeded_and_exposure_scales():
    world = load_world("straight_corridor")
    noisy = SimCameraConfig(noise_std_grey=4.0)

    def shot(cfg, seed):
        cam = VirtualCamera(world, CameraConfig(), cfg, np.random.default_rng(seed))
        img = cam.render((0, 0, -1.5), 0, 0, 0, 0.0).bgr
        cam.release()
        return img.astype(np.float32)

    clean = shot(SimCameraConfig(), 0)
    a, b, c = shot(noisy, 1), shot(noisy, 1), shot(noisy, 2)
    np.testing.assert_array_equal(a, b)
    assert (a != c).any()
    assert np.std(a - clean) == pytest.approx(4.0, rel=0.15)
    dark = shot(SimCameraConfig(exposure_gain=0.5), 0)
    assert dark.mean() == pytest.approx(0.5 * clean.mean(), rel=0.02)


def test_sensor_noise_is_new_each_frame_zero_mean_and_independent_per_channel():
    """Drawn in the shader from each frame's seed: two frames of one pose share no noise
    (else the flow could track it), and the channels and pixels are uncorrelated."""
    world = load_world("straight_corridor")
    cam = VirtualCamera(
        world, CameraConfig(), SimCameraConfig(noise_std_grey=4.0), np.random.default_rng(3)
    )
    exact = VirtualCamera(world, CameraConfig(), SimCameraConfig(), np.random.default_rng(3))
    clean = exact.render((0, 0, -1.5), 0, 0, 0, 0.0).bgr.astype(np.float32)
    n1, n2 = (cam.render((0, 0, -1.5), 0, 0, 0, 0.0).bgr.astype(np.float32) - clean for _ in "ab")
    cam.release()
    exact.release()
    inner = (clean > 16) & (clean < 240)  # away from the clamp at 0 and 255
    assert abs(n1[inner].mean()) < 0.1
    assert np.std((n1 - n2)[inner]) == pytest.approx(4.0 * np.sqrt(2.0), rel=0.1)
    assert abs(np.corrcoef(n1[..., 0].ravel(), n1[..., 2].ravel())[0, 1]) < 0.03
    assert abs(np.corrcoef(n1[:, :-1, 1].ravel(), n1[:, 1:, 1].ravel())[0, 1]) < 0.03


def test_missing_opengl_says_what_to_install(monkeypatch):
    import moderngl

    import beesight.sitl.render.renderer as renderer

    def broken(**_):
        raise Exception("libEGL.so.1: cannot open shared object file")

    monkeypatch.setattr(renderer, "_CONTEXT", None)
    monkeypatch.setattr(moderngl, "create_standalone_context", broken)
    with pytest.raises(RendererError) as err:
        renderer.shared_context()
    assert "libEGL.so.1" in str(err.value) and INSTALL_HINT in str(err.value)
