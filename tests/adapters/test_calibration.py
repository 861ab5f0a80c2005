"""Calibration files (OpenCV and ROS), the lens model, and a distorted 640x480 camera reading
the same L/M/R as the paper's 320x200 pinhole one."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from beesight.companion.config import load_config
from beesight.companion.loop.camera import read_video
from beesight.config.errors import ConfigError, FrameError
from beesight.sitl.render.renderer import Renderer
from beesight.sitl.render.synthetic import DistortingLens
from beesight.sitl.world.files import load_world
from beesight.vision.calibration import CameraModel, PointUndistorter, load_calibration
from beesight.vision.config import VisionConfig
from beesight.vision.frames import rotation_world_from_body
from beesight.vision.pipeline import VisionPipeline
from beesight.vision.translation import CameraVelocity
from beesight.vision.types import BodyRates, CameraIntrinsics, Frame

K640 = CameraIntrinsics(640, 480, 320.0, 320.0, 319.5, 239.5)
# a wide board camera's barrel distortion (k1 k2 p1 p2 k3): corners move by ~60 px
D = (-0.28, 0.08, 0.0005, -0.0003, 0.0)
ROS_YAML = """\
image_width: 640
image_height: 480
camera_name: board_cam
camera_matrix:
  rows: 3
  cols: 3
  data: [320.0, 0.0, 319.5, 0.0, 320.0, 239.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.28, 0.08, 0.0005, -0.0003, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [320.0, 0.0, 319.5, 0.0, 0.0, 320.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
"""


def write_opencv(path: Path, k=K640, d=D, size=(640, 480)) -> Path:
    """As OpenCV's calibration sample writes it (cv::FileStorage, !!opencv-matrix)."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", size[0])
    fs.write("image_height", size[1])
    fs.write(
        "camera_matrix",
        np.array([[k.fx_px, 0, k.cx_px], [0, k.fy_px, k.cy_px], [0, 0, 1]], np.float64),
    )
    fs.write("distortion_coefficients", np.array([d], np.float64))
    fs.release()
    return path


def test_opencv_and_ros_files_give_the_same_model(tmp_path):
    ros = tmp_path / "ost.yaml"
    ros.write_text(ROS_YAML)
    a = load_calibration(write_opencv(tmp_path / "camera.yml"))
    b = load_calibration(ros)
    assert a.intrinsics == b.intrinsics == K640
    assert a.distortion == b.distortion == D
    assert not a.fisheye and a.distorted


def test_fisheye_model_is_read(tmp_path):
    text = ROS_YAML.replace("plumb_bob", "equidistant").replace(
        "data: [-0.28, 0.08, 0.0005, -0.0003, 0.0]", "data: [0.1, -0.02, 0.003, 0.0]"
    )
    (tmp_path / "fe.yaml").write_text(text)
    m = load_calibration(tmp_path / "fe.yaml")
    assert m.fisheye and m.distortion == (0.1, -0.02, 0.003, 0.0)
    u = PointUndistorter(m)
    pts = np.array([[100.0, 80.0], [320.0, 240.0], [600.0, 400.0]])
    np.testing.assert_allclose(u.points(u.distort(pts)), pts, atol=1e-2)


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda t: t.replace("image_width: 640\n", ""), "image_width"),
        (
            lambda t: t.replace("data: [320.0, 0.0, 319.5", "data: [-320.0, 0.0, 319.5"),
            "camera_matrix",
        ),
        (lambda t: t.replace("plumb_bob", "kannala"), "distortion_model"),
        (lambda t: t.replace("0.0005, -0.0003, 0.0]", "0.0005]"), "distortion_coefficients"),
    ],
)
def test_bad_calibration_names_file_and_key(tmp_path, edit, key):
    path = tmp_path / "cam.yaml"
    path.write_text(edit(ROS_YAML))
    with pytest.raises(ConfigError) as err:
        load_calibration(path)
    assert str(path) in str(err.value) and key in str(err.value)


def test_config_names_the_config_file_and_key(tmp_path):
    cfg_path = tmp_path / "board.toml"
    cfg_path.write_text(f'[camera]\ncalibration = "{tmp_path / "nope.yaml"}"\n')
    with pytest.raises(ConfigError) as err:
        load_config(cfg_path)
    text = str(err.value)
    assert str(cfg_path) in text and "camera.calibration" in text and "not found" in text
    (tmp_path / "garbage.yaml").write_text("::: not yaml [")
    cfg_path.write_text(f'[camera]\ncalibration = "{tmp_path / "garbage.yaml"}"\n')
    with pytest.raises(ConfigError, match="camera.calibration"):
        load_config(cfg_path)


def test_points_round_trip_and_frames_of_another_aspect_are_refused(tmp_path):
    m = load_calibration(write_opencv(tmp_path / "c.yml"))
    u = PointUndistorter(m)
    pts = np.array([[5.0, 5.0], [319.5, 239.5], [630.0, 470.0], [100.0, 400.0]])
    np.testing.assert_allclose(u.points(u.distort(pts)), pts, atol=1e-2)
    assert np.hypot(*(u.distort(pts[:1]) - pts[:1]).T)[0] > 40.0, "the corner really moves"
    pipe = VisionPipeline(VisionConfig(), m)
    with pytest.raises(FrameError, match="calibration"):
        pipe.process(Frame(np.zeros((200, 320, 3), np.uint8), 0.0))
    # the calibrated size, or the same aspect scaled, is accepted
    assert pipe.process(Frame(np.zeros((480, 640, 3), np.uint8), 0.0)) is None
    assert (
        VisionPipeline(VisionConfig(), m).process(Frame(np.zeros((240, 320), np.uint8), 0)) is None
    )


FPS = 10.0
N_FRAMES = 30


def _pose(t_s: float):
    """Forward at 1 m/s, 0.3 m right of the centre line, pitching and yawing (a gusty hover
    drift): the angles, and their mean rates over a frame interval."""
    return 0.08 * math.sin(2 * math.pi * 0.4 * t_s), 0.1 * math.sin(2 * math.pi * 0.3 * t_s)


def _mean_rates(t0: float, t1: float) -> BodyRates:
    (p0, y0), (p1, y1) = _pose(t0), _pose(t1)
    return BodyRates(0.0, (p1 - p0) / (t1 - t0), (y1 - y0) / (t1 - t0))


def _record(path: Path, renderer: Renderer, size_wh, lens: DistortingLens | None = None) -> Path:
    """Renders the flight and writes it as an MJPG video, as a board camera's recording."""
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, size_wh)
    assert out.isOpened()
    for i in range(N_FRAMES):
        t = i / FPS
        pitch, yaw = _pose(t)
        img = renderer.render((1.0 * t, 0.3, -1.5), rotation_world_from_body(0.0, pitch, yaw), t)
        out.write(img.bgr if lens is None else lens.apply(img.bgr))
    out.release()
    return path


def _lmr(video: Path, model) -> np.ndarray:
    """(N, 3) scaled L/M/R of the decoded video through the vision stage, with the rates and
    velocity the autopilot would report."""
    pipe = VisionPipeline(VisionConfig(), model)
    rows, prev_t = [], None
    for frame in read_video(str(video)):
        rates = _mean_rates(prev_t, frame.timestamp_s) if prev_t is not None else None
        rf = pipe.process(frame, rates, CameraVelocity(1.0, 0.0, 0.0))
        prev_t = frame.timestamp_s
        if rf is not None:
            rows.append((rf.left.scaled, rf.middle.scaled, rf.right.scaled))
    assert len(rows) == N_FRAMES - 1
    return np.array(rows)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    folder = tmp_path_factory.mktemp("calibration")
    world = load_world("straight_corridor")
    model = CameraModel(K640, D)
    lens = DistortingLens(model)
    small = Renderer(world, CameraIntrinsics.from_hfov(320, 200, 90.0))
    wide = Renderer(world, lens.canvas)
    try:
        a = _record(folder / "pinhole_320x200.avi", small, (320, 200))
        b = _record(folder / "distorted_640x480.avi", wide, (640, 480), lens)
    finally:
        small.release()
        wide.release()
    return a, b, write_opencv(folder / "camera.yml")


TOLERANCE = 0.4
"""Mean |difference| of each region's scaled flow (0-10) over the 3 s flight. Residuals come
from the lens compressing the periphery (tracking there differs) and JPEG."""


def test_a_distorted_640x480_camera_with_its_calibration_reads_like_the_320x200(recordings):
    pinhole, distorted, calib = recordings
    cfg_cam = replace(load_config().camera, width_px=640, height_px=480, calibration=str(calib))
    ref = _lmr(pinhole, CameraIntrinsics.from_hfov(320, 200, 90.0))
    got = _lmr(distorted, cfg_cam.model())
    err = np.abs(got - ref).mean(axis=0)
    assert ref.mean(axis=0).min() > 0.5, "the corridor reads as flow in every region"
    assert (err < TOLERANCE).all(), f"mean |dL dM dR| {err} vs {TOLERANCE}"
    # without the calibration (a pinhole of the same matrix) the lens shows: the test can fail
    naive = _lmr(distorted, CameraModel(K640))
    naive_err = np.abs(naive - ref).mean(axis=0)
    assert (naive_err > err).all() and naive_err.max() > TOLERANCE, naive_err
