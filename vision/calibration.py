"""The camera's lens model: pinhole intrinsics and, from a calibration file, lens distortion.

A board camera is calibrated once (OpenCV's ``calibrateCamera`` sample, or ROS's
``camera_calibration``) and its file named by ``[camera] calibration``. Both formats are read:

- OpenCV ``FileStorage`` YAML/XML/JSON, as written by OpenCV's calibration sample
  (``samples/cpp/calibration.cpp``): ``image_width``, ``image_height``, ``camera_matrix`` and
  ``distortion_coefficients`` as ``!!opencv-matrix``; an optional ``distortion_model``
  (``fisheye`` for ``cv::fisheye``).
- ROS ``sensor_msgs/CameraInfo`` YAML, as written by ``camera_calibration``
  (``camera_calibration_parsers``): ``image_width``, ``image_height``,
  ``camera_matrix: {rows, cols, data}``, ``distortion_model`` (``plumb_bob``,
  ``rational_polynomial`` or ``equidistant``) and ``distortion_coefficients: {data}``.

Only the flow's sample points are undistorted (``cv2.undistortPoints`` /
``cv2.fisheye.undistortPoints``), never the whole image: the flow is measured on the image as it
arrives, and each sample and its displaced position are mapped to the ideal pinhole camera of
the same matrix, where derotation, sidestep compensation and the regions work. That costs one
call on ~600 points a frame, where remapping the image costs a pass over every pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from beesight.config.errors import ConfigError, FrameError
from beesight.vision.types import CameraIntrinsics, FlowField

ASPECT_TOLERANCE = 0.01
"""Relative difference of width/height ratios accepted as "the same aspect"."""

_ITERATE = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-6)
"""cv2.undistortPoints' default 5 iterations leave ~0.06 px at a wide lens's corners."""
_STANDARD_LENGTHS = (4, 5, 8, 12, 14)  # OpenCV's distCoeffs lengths (k1 k2 p1 p2 [k3 ...])
_FISHEYE = ("fisheye", "equidistant")
_STANDARD = ("", "plumb_bob", "rational_polynomial", "radtan", "opencv")


@dataclass(frozen=True)
class CameraModel:
    """The camera whose frames arrive: ``intrinsics`` at its own size, lens ``distortion``.

    ``distortion``: OpenCV's coefficients (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1..s4 [tx ty]]]]), or
    ``fisheye`` ones (k1..k4); empty for an ideal pinhole. They act on normalised image
    coordinates, so a resampled frame keeps them and only the matrix is scaled.
    ``source`` names where the model came from, for messages.
    """

    intrinsics: CameraIntrinsics
    distortion: tuple[float, ...] = ()
    fisheye: bool = False
    source: str = "[camera]"

    @property
    def distorted(self) -> bool:
        return any(c != 0.0 for c in self.distortion)

    def check_size(self, width_px: int, height_px: int) -> None:
        """A frame of another aspect ratio than this model's would be squashed and its flow
        read with the wrong vertical focal length (a 640x480 camera configured as 320x200:
        fy 160 where 133 is right), so it is refused, naming what to change."""
        k = self.intrinsics
        if abs((width_px / height_px) / (k.width_px / k.height_px) - 1.0) > ASPECT_TOLERANCE:
            fix = (
                "calibrate the camera at the size it delivers"
                if self.source != "[camera]"
                else "set [camera] width_px/height_px (and hfov_deg) to what the camera "
                "delivers, or give [camera] calibration"
            )
            raise FrameError(
                f"the camera delivers {width_px}x{height_px} px, {self.source} says "
                f"{k.width_px}x{k.height_px}: another aspect ratio; {fix}"
            )

    def scaled_to(self, width_px: int, height_px: int) -> CameraModel:
        """The same camera resampled to ``width_px`` x ``height_px`` (e.g. the working size)."""
        return replace(self, intrinsics=self.intrinsics.scaled_to(width_px, height_px))


def _undistort_points(src: np.ndarray, k: np.ndarray, d: np.ndarray) -> np.ndarray:
    """cv2.undistortPoints iterated to convergence: OpenCV 5 takes the criteria there, 4.x
    has them in undistortPointsIter."""
    iterate = getattr(cv2, "undistortPointsIter", None)
    if iterate is not None:
        return iterate(src, k, d, None, k, _ITERATE)
    return cv2.undistortPoints(src, k, d, None, None, k, _ITERATE)


def pinhole(intrinsics: CameraIntrinsics) -> CameraModel:
    return CameraModel(intrinsics)


class PointUndistorter:
    """Maps a :class:`FlowField` measured on distorted images to the ideal pinhole camera of the
    same matrix: each sample point and its displaced position are undistorted, and the flow is
    their difference over the frame interval. The undistorted sample grid is cached for the
    last points array (flow methods sample a fixed grid), so it is the same array each frame
    and the region assignment downstream stays cached too."""

    def __init__(self, model: CameraModel) -> None:
        self.model = model
        k = model.intrinsics
        self._k = np.array([[k.fx_px, 0.0, k.cx_px], [0.0, k.fy_px, k.cy_px], [0.0, 0.0, 1.0]])
        self._d = np.asarray(model.distortion, np.float64)
        self._src: np.ndarray | None = None
        self._points_u = np.empty((0, 2), np.float32)

    def points(self, points_xy_px: np.ndarray) -> np.ndarray:
        """(N, 2) float32 undistorted pixel positions of distorted ``points_xy_px``."""
        src = np.ascontiguousarray(points_xy_px, np.float64).reshape(-1, 1, 2)
        if src.shape[0] == 0:
            return np.empty((0, 2), np.float32)
        if self.model.fisheye:
            out = cv2.fisheye.undistortPoints(src, self._k, self._d, P=self._k)
        else:
            out = _undistort_points(src, self._k, self._d)
        return out.reshape(-1, 2).astype(np.float32)

    def distort(self, points_xy_px: np.ndarray) -> np.ndarray:
        """(N, 2) float64: where the lens images the ideal pinhole positions ``points_xy_px``."""
        k = self.model.intrinsics
        p = np.asarray(points_xy_px, np.float64)
        norm = np.stack([(p[:, 0] - k.cx_px) / k.fx_px, (p[:, 1] - k.cy_px) / k.fy_px], 1)
        if self.model.fisheye:
            out = cv2.fisheye.distortPoints(norm.reshape(-1, 1, 2), self._k, self._d)
        else:
            xyz = np.concatenate([norm, np.ones((len(norm), 1))], 1)
            out, _ = cv2.projectPoints(xyz, np.zeros(3), np.zeros(3), self._k, self._d)
        return out.reshape(-1, 2)

    def sample_points(self, grid_xy_px: np.ndarray, shape_hw: tuple[int, int]) -> np.ndarray:
        """(M, 2) float32: the distorted positions of the ideal camera's regular sample grid
        that fall inside the image and map back to where they came from (a lens model folds
        over far outside its calibrated field; those are dropped). Sampling the flow there
        spreads the undistorted samples as evenly as the pinhole camera's, so each region's
        trimmed mean weighs the scene as it would without distortion."""
        h, w = shape_hw
        d = self.distort(grid_xy_px)
        inside = (d[:, 0] >= 0) & (d[:, 0] <= w - 1) & (d[:, 1] >= 0) & (d[:, 1] <= h - 1)
        d = d[inside]
        back = self.points(d).astype(np.float64)
        ok = np.hypot(*(back - grid_xy_px[inside]).T) < 0.1
        return np.ascontiguousarray(d[ok], np.float32)

    def __call__(self, field: FlowField) -> FlowField:
        if field.points_xy_px is not self._src:
            self._src = field.points_xy_px
            self._points_u = self.points(field.points_xy_px)
        p = field.points_xy_px
        moved = p + np.where(field.valid[:, None], field.flow_px_s * np.float32(field.dt_s), 0.0)
        moved_u = self.points(moved)
        flow = (moved_u - self._points_u) * np.float32(1.0 / field.dt_s)
        # as a flow method treats a track that leaves the image: the ideal camera's image
        k = self.model.intrinsics
        x, y = moved_u[:, 0], moved_u[:, 1]
        inside = (x >= 0) & (x <= k.width_px - 1) & (y >= 0) & (y <= k.height_px - 1)
        return replace(
            field, points_xy_px=self._points_u, flow_px_s=flow, valid=field.valid & inside
        )


def _fail(path: Path, reason: str, key: str = "") -> ConfigError:
    return ConfigError(reason, key=key, source=str(path))


def _numbers(node, path: Path, key: str) -> list[float]:
    """The numbers of an ``!!opencv-matrix``, a ROS ``{rows, cols, data}`` map or a list."""
    if node.isNone():
        return []
    if node.isMap() and node.getNode("dt").isNone():  # ROS: {rows, cols, data}
        node = node.getNode("data")
    if node.isSeq():
        values = [node.at(i).real() for i in range(node.size())]
    else:
        try:
            mat = node.mat()
        except cv2.error:
            mat = None
        if mat is None:
            raise _fail(path, "must be a matrix or a list of numbers", key)
        values = [float(v) for v in mat.reshape(-1)]
    if not all(math.isfinite(v) for v in values):
        raise _fail(path, f"must be finite numbers; got {values}", key)
    return values


def load_calibration(path: str | Path) -> CameraModel:
    """The :class:`CameraModel` of an OpenCV or ROS calibration file; a ConfigError naming the
    file and key otherwise."""
    path = Path(path)
    if not path.is_file():
        raise _fail(path, "calibration file not found")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # the parser's error, raised or as a SystemError
        cause = getattr(exc, "err", None) or exc.__cause__ or exc
        raise _fail(path, f"not an OpenCV or ROS calibration file: {cause}") from None
    try:
        if not fs.isOpened():
            raise _fail(path, "not an OpenCV or ROS calibration file (YAML, XML or JSON)")
        size = []
        for key in ("image_width", "image_height"):
            node = fs.getNode(key)
            value = node.real() if not node.isNone() else 0.0
            if not (value >= 1 and value == int(value)):
                raise _fail(path, f"must be a positive integer (pixels); got {value!r}", key)
            size.append(int(value))
        k = _numbers(fs.getNode("camera_matrix"), path, "camera_matrix")
        if len(k) != 9:
            raise _fail(path, f"must be a 3x3 matrix; got {len(k)} numbers", "camera_matrix")
        fx, fy, cx, cy = k[0], k[4], k[2], k[5]
        if not (fx > 0.0 and fy > 0.0) or k[1] != 0.0 or k[3] != 0.0 or k[6:] != [0, 0, 1]:
            raise _fail(
                path, f"must be [fx 0 cx; 0 fy cy; 0 0 1] with fx, fy > 0; got {k}", "camera_matrix"
            )
        d = _numbers(fs.getNode("distortion_coefficients"), path, "distortion_coefficients")
        model_node = fs.getNode("distortion_model")
        model = model_node.string().strip().lower() if not model_node.isNone() else ""
    finally:
        fs.release()
    if model in _FISHEYE:
        if len(d) != 4:
            raise _fail(
                path, f"a fisheye model has 4 coefficients; got {len(d)}", "distortion_coefficients"
            )
    elif model in _STANDARD:
        if d and len(d) not in _STANDARD_LENGTHS:
            raise _fail(
                path,
                f"must have 4, 5, 8, 12 or 14 coefficients (OpenCV's model); got {len(d)}",
                "distortion_coefficients",
            )
    else:
        raise _fail(
            path,
            f"unsupported; allowed: plumb_bob, rational_polynomial, equidistant (or fisheye); "
            f"got {model!r}",
            "distortion_model",
        )
    intrinsics = CameraIntrinsics(size[0], size[1], fx, fy, cx, cy)
    return CameraModel(intrinsics, tuple(d), model in _FISHEYE, f"calibration {path}")
