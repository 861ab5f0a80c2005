"""The harness's OpenGL frames. OpenGL eye space: x right, y up, z backward =
diag(1, -1, -1) times the OpenCV camera. The world, body and camera frames are
:mod:`beesight.vision.frames`'.
"""

from __future__ import annotations

import numpy as np

from beesight.vision.frames import CAMERA_FROM_BODY

GL_FROM_CAMERA = np.diag([1.0, -1.0, -1.0])


def view_matrix_gl(position_ned_m: np.ndarray, r_world_from_body: np.ndarray) -> np.ndarray:
    """4x4 world (NED) -> OpenGL eye transform of the forward camera at the body pose."""
    r = GL_FROM_CAMERA @ CAMERA_FROM_BODY @ r_world_from_body.T
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = -r @ np.asarray(position_ned_m, dtype=np.float64)
    return m


def projection_matrix_gl(
    fx: float, fy: float, cx: float, cy: float, width: int, height: int, near_m: float, far_m: float
) -> np.ndarray:
    """4x4 OpenGL projection reproducing the pinhole (fx, fy, cx, cy) with OpenCV pixel
    centres, for an image read back top row first."""
    m = np.zeros((4, 4))
    m[0, 0] = 2.0 * fx / width
    m[0, 2] = 1.0 - 2.0 * (cx + 0.5) / width
    m[1, 1] = 2.0 * fy / height
    m[1, 2] = 2.0 * (cy + 0.5) / height - 1.0
    m[2, 2] = -(far_m + near_m) / (far_m - near_m)
    m[2, 3] = -2.0 * far_m * near_m / (far_m - near_m)
    m[3, 2] = -1.0
    return m
