"""Known image motion from photographic textures: ground truth for flow tests and benchmarks.

Textures come from scikit-image's bundled data (no download). Motions are exact warps of one
texture: translations, expansion about a point (looming) and pure camera rotation (the
homography K R K^-1, which is what a rotating pinhole camera sees whatever the depth).
"""

from __future__ import annotations

import cv2
import numpy as np

from beesight.sitl.render.textures import PHOTO_TEXTURES, TextureError, photo
from beesight.vision.calibration import CameraModel, PointUndistorter
from beesight.vision.types import BodyRates, CameraIntrinsics


def photo_texture(name: str, size_wh: tuple[int, int] = (320, 200)) -> np.ndarray:
    """(H, W) uint8 gray texture ``name`` from scikit-image, resampled to ``size_wh``."""
    if name not in PHOTO_TEXTURES:
        raise TextureError(f"unknown photo texture {name!r}; choose from {PHOTO_TEXTURES}")
    gray = np.round(photo(name) * 255.0).astype(np.uint8)
    return cv2.resize(gray, size_wh, interpolation=cv2.INTER_AREA)


def _warp(image: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    h, w = image.shape[:2]
    if matrix.shape == (2, 3):
        return cv2.warpAffine(
            image, matrix, (w, h), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT
        )
    return cv2.warpPerspective(
        image, matrix, (w, h), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT
    )


def translate(image: np.ndarray, dx_px: float, dy_px: float) -> np.ndarray:
    """``image`` moved by (dx, dy): content at x appears at x + dx."""
    return _warp(image, np.float32([[1, 0, dx_px], [0, 1, dy_px]]))


def expand(image: np.ndarray, factor: float, centre_xy_px: tuple[float, float]) -> np.ndarray:
    """``image`` scaled by ``factor`` about a centre: the flow of approaching a frontal plane."""
    cx, cy = centre_xy_px
    m = np.float32([[factor, 0, (1 - factor) * cx], [0, factor, (1 - factor) * cy]])
    return _warp(image, m)


def expansion_flow_px(
    points_xy_px: np.ndarray, factor: float, centre_xy_px: tuple[float, float]
) -> np.ndarray:
    """(N, 2) true displacement of :func:`expand` at the points."""
    return (points_xy_px - np.asarray(centre_xy_px, np.float32)) * np.float32(factor - 1.0)


def rotation_homography(intrinsics: CameraIntrinsics, rates: BodyRates, dt_s: float) -> np.ndarray:
    """3x3 homography mapping pixels of a frame to the next after the camera rotated at
    ``rates`` (FRD body, forward camera) for ``dt_s``. OpenCV's Rodrigues on purpose, not
    :func:`beesight.vision.derotation.camera_rotation`: the ground truth of the derotation
    tests must not share the code it checks."""
    k = np.array(
        [
            [intrinsics.fx_px, 0, intrinsics.cx_px],
            [0, intrinsics.fy_px, intrinsics.cy_px],
            [0, 0, 1],
        ],
        dtype=np.float64,
    )
    # camera axes: x = body y, y = body z, z = body x
    w_cam = np.array([rates.pitch_rad_s, rates.yaw_rad_s, rates.roll_rad_s]) * dt_s
    r_cam, _ = cv2.Rodrigues(w_cam)
    # a static point P in the old camera frame is at R^T P in the new one
    return k @ r_cam.T @ np.linalg.inv(k)


def rotate_camera(
    image: np.ndarray, intrinsics: CameraIntrinsics, rates: BodyRates, dt_s: float
) -> np.ndarray:
    """What the camera sees after rotating at ``rates`` for ``dt_s`` (a far-field view)."""
    return _warp(image, rotation_homography(intrinsics, rates, dt_s))


def to_bgr(gray: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)


class DistortingLens:
    """Images as a distorted lens ``model`` would: render the ideal pinhole view on a wider
    ``canvas`` (the same focal length, margins so that a barrel lens's corners are covered),
    then :meth:`apply` remaps it to the distorted image (for each distorted pixel, its
    undistorted position, ``cv2.undistortPoints``). Ground truth for calibration tests."""

    def __init__(self, model: CameraModel, margin: float = 0.25) -> None:
        k = model.intrinsics
        w, h = k.width_px, k.height_px
        mx, my = round(w * margin), round(h * margin)
        self.canvas = CameraIntrinsics(
            w + 2 * mx, h + 2 * my, k.fx_px, k.fy_px, k.cx_px + mx, k.cy_px + my
        )
        uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        distorted = np.stack([uu.ravel(), vv.ravel()], 1)
        ideal = PointUndistorter(model).points(distorted).reshape(h, w, 2)
        self._map_x = np.ascontiguousarray(ideal[..., 0] + mx, np.float32)
        self._map_y = np.ascontiguousarray(ideal[..., 1] + my, np.float32)

    def apply(self, canvas_image: np.ndarray) -> np.ndarray:
        return cv2.remap(canvas_image, self._map_x, self._map_y, cv2.INTER_LINEAR)
