"""The per-frame path: preprocessing switches and bad input handling."""

from dataclasses import replace

import numpy as np
import pytest

from beesight.config.errors import FrameError
from beesight.sitl.render.synthetic import to_bgr, translate
from beesight.vision.config import PreprocessConfig, VisionConfig
from beesight.vision.draw import draw_flow
from beesight.vision.pipeline import VisionPipeline
from beesight.vision.preprocess import Preprocessor, stretch_lut, to_gray
from beesight.vision.types import CameraIntrinsics, Frame

K = CameraIntrinsics.from_hfov(320, 200, 90.0)


def _pipe(**flow):
    cfg = VisionConfig()
    return VisionPipeline(replace(cfg, flow=replace(cfg.flow, **flow)), K)


def test_first_frame_is_no_flow_yet_then_flow(textures):
    pipe = _pipe()
    tex = textures["gravel"]
    assert pipe.process(Frame(tex, 0.0)) is None
    rf = pipe.process(Frame(translate(tex, 1.0, 0.0), 0.1))
    assert rf is not None and rf.timestamp_s == 0.1
    assert rf.middle.flow_x_px_s == pytest.approx(10.0, rel=0.1)


def test_bgr_gray_and_other_sizes_are_accepted(textures):
    tex = textures["grass"]
    big = np.kron(tex, np.ones((2, 2), np.uint8))  # 640x400 input, resized to 320x200
    pipe = VisionPipeline(VisionConfig(), K.scaled_to(640, 400))
    pipe.process(Frame(to_bgr(big), 0.0))
    rf = pipe.process(Frame(to_bgr(np.roll(big, 4, axis=1)), 0.1))
    assert rf.middle.flow_x_px_s == pytest.approx(20.0, rel=0.15)  # 4 px at 640 = 2 px at 320
    assert pipe.last_field.image_size_hw == (200, 320)


@pytest.mark.parametrize(
    ("image", "match"),
    [
        (np.zeros((0, 0), np.uint8), "empty"),
        (np.zeros((200, 320), np.float32), "uint8"),
        (np.zeros((200, 320, 2), np.uint8), "shape"),
        (np.zeros((4, 4), np.uint8), "too small"),
        ("not an image", "numpy array"),
    ],
)
def test_bad_frames_raise_frame_error_and_keep_the_stream(textures, image, match):
    pipe = _pipe()
    tex = textures["gravel"]
    pipe.process(Frame(tex, 0.0))
    with pytest.raises(FrameError, match=match):
        pipe.process(Frame(image, 0.1))
    rf = pipe.process(Frame(translate(tex, 1.0, 0.0), 0.2))
    assert rf.dt_s == pytest.approx(0.2), "the bad frame did not replace the good one"


def test_size_change_mid_stream_is_refused_until_reset(textures):
    pipe = _pipe()
    tex = textures["gravel"]
    pipe.process(Frame(tex, 0.0))
    with pytest.raises(FrameError, match="size changed mid-stream from 320x200 to 160x100"):
        pipe.process(Frame(tex[::2, ::2].copy(), 0.1))
    pipe.reset()
    assert pipe.process(Frame(tex[::2, ::2].copy(), 0.2)) is None


@pytest.mark.parametrize("t", [0.0, -1.0, float("nan")])
def test_timestamps_must_be_finite_and_increase(textures, t):
    pipe = _pipe()
    tex = textures["gravel"]
    pipe.process(Frame(tex, 0.0))
    with pytest.raises(FrameError, match="timestamp"):
        pipe.process(Frame(tex, t))


def test_preprocessing_steps_are_switchable(textures):
    tex = (textures["brick"] // 4 + 60).astype(np.uint8)  # low contrast
    plain = Preprocessor(PreprocessConfig(equalization="none"))(tex).enhanced
    np.testing.assert_array_equal(plain, tex)
    for eq in ("global", "clahe"):
        out = Preprocessor(PreprocessConfig(equalization=eq))(tex).enhanced
        assert out.std() > 2 * tex.std(), eq
    stretched = Preprocessor(PreprocessConfig(equalization="none", contrast_stretch=True))(tex)
    assert stretched.enhanced.min() == 0 and stretched.enhanced.max() == 255
    np.testing.assert_array_equal(stretched.gray, tex)  # texture is measured before enhancing
    blurred = Preprocessor(PreprocessConfig(equalization="none", blur=True, blur_kernel_px=5))
    assert blurred(tex).enhanced.std() < tex.std()
    same = Preprocessor(PreprocessConfig(resize=False))(tex[:100, :150])
    assert same.enhanced.shape == (100, 150)


def test_stretch_lut_maps_percentiles_to_full_range():
    gray = np.repeat(np.arange(100, 200, dtype=np.uint8), 10).reshape(10, 100)
    lut = stretch_lut(gray, 0.0)
    assert lut[100] == 0 and lut[199] == 255


def test_gray_from_bgra_and_single_channel():
    bgra = np.zeros((20, 30, 4), np.uint8)
    bgra[..., 1] = 200
    assert to_gray(bgra).shape == (20, 30) and to_gray(bgra).max() > 0
    assert to_gray(np.zeros((20, 30, 1), np.uint8)).shape == (20, 30)


def test_uniform_wall_reads_as_low_confidence_even_after_equalisation():
    """The paper's failure case: a uniform surface gives no flow. With sensor noise,
    equalisation would invent texture; confidence is measured on the raw image."""
    rng = np.random.default_rng(3)
    pipe = _pipe()
    for i in range(2):
        wall = np.clip(128 + rng.normal(0, 1.0, (200, 320)), 0, 255).astype(np.uint8)
        rf = pipe.process(Frame(wall, 0.1 * i))
    assert rf.confidence < 0.3


def test_debug_drawing_shows_vectors_and_regions(textures):
    pipe = _pipe()
    tex = textures["gravel"]
    pipe.process(Frame(tex, 0.0))
    rf = pipe.process(Frame(translate(tex, 3.0, 0.0), 0.1))
    img = draw_flow(
        pipe.last_preprocessed.enhanced,
        pipe.last_field,
        VisionConfig().regions,
        rf,
        arrow_scale_s=0.1,
    )
    assert img.shape == (200, 320, 3)
    green = (img[..., 1] > 200) & (img[..., 0] < 50) & (img[..., 2] < 50)
    assert green.sum() > 100, "flow arrows are drawn"
    assert (img[:, 106, 0] > 200).mean() > 0.8, "region boundary is drawn"


def test_a_frame_of_another_aspect_than_the_configured_camera_is_refused():
    """A 640x480 camera configured as 320x200 would be squashed and its flow read with the
    wrong fy (160 where 133 is right); the same aspect at another size is scaled."""
    from beesight.companion.config import load_config

    cfg = load_config(None)
    pipe = VisionPipeline(cfg.vision, cfg.camera.intrinsics())
    wrong = np.zeros((480, 640, 3), np.uint8)
    with pytest.raises(FrameError, match=r"640x480 px, \[camera\] says 320x200"):
        pipe.process(Frame(wrong, 0.0))
    pipe.process(Frame(np.zeros((400, 640, 3), np.uint8), 0.0))  # 16:10: accepted
    k = pipe.camera.scaled_to(320, 200).intrinsics
    assert k.fy_px == pytest.approx(160.0)
    # configured as what a 640x480 camera delivers: fy at the working 320x200 is 133
    vga = CameraIntrinsics.from_hfov(640, 480, 90.0).scaled_to(320, 200)
    assert vga.fy_px == pytest.approx(133.33, abs=0.01) and vga.fx_px == pytest.approx(160.0)
