"""Removal of the rotational part of optical flow, given body angular rates.

Camera axes (x right, y down, z forward) relate to the FRD body axes of a forward-looking
camera as x_cam = y_body, y_cam = z_body, z_cam = x_body. A rotation of the camera moves the
image of every static point by the homography K R^T K^-1, whatever its depth, where R is the
rotation over the frame interval (constant rates: angle = w dt). Subtracting that displacement
leaves the translational flow, which carries nearness. For small angles it reduces to the
familiar instantaneous field (Longuet-Higgins & Prazdny, 1980), in normalised coordinates

    x' = x y w_x - (1 + x^2) w_y + y w_z
    y' = (1 + y^2) w_x - x y w_y - x w_z

but the finite rotation is exact for a 10 fps camera and costs no more.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from vision.errors import RatesError
from vision.types import BodyRates, CameraIntrinsics, FlowField


def check_rates(rates: BodyRates) -> None:
    for name in ("roll_rad_s", "pitch_rad_s", "yaw_rad_s"):
        value = getattr(rates, name)
        is_number = isinstance(value, int | float) and not isinstance(value, bool)
        if not is_number or not math.isfinite(value):
            raise RatesError(f"body rate {name} must be a finite number; got {value!r}")


def camera_rotation(rates: BodyRates, dt_s: float) -> np.ndarray:
    """3x3 rotation of the camera over ``dt_s`` at constant ``rates`` (Rodrigues' formula)."""
    w = np.array([rates.pitch_rad_s, rates.yaw_rad_s, rates.roll_rad_s], dtype=np.float64) * dt_s
    theta = float(np.linalg.norm(w))
    if theta < 1e-12:
        return np.eye(3)
    k = w / theta
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(theta) * kx + (1.0 - math.cos(theta)) * (kx @ kx)


def _camera_matrices(intrinsics: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    fx, fy, cx, cy = intrinsics.fx_px, intrinsics.fy_px, intrinsics.cx_px, intrinsics.cy_px
    k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    k_inv = np.array([[1.0 / fx, 0.0, -cx / fx], [0.0, 1.0 / fy, -cy / fy], [0.0, 0.0, 1.0]])
    return k, k_inv


def rotational_flow_px_s(
    points_xy_px: np.ndarray, intrinsics: CameraIntrinsics, rates: BodyRates, dt_s: float
) -> np.ndarray:
    """(N, 2) float32 mean image velocity (px/s) over ``dt_s`` that rotation at ``rates``
    causes at ``points_xy_px`` (positions in the earlier frame)."""
    check_rates(rates)
    k, k_inv = _camera_matrices(intrinsics)
    h = (k @ camera_rotation(rates, dt_s).T @ k_inv).astype(np.float32)
    p = points_xy_px
    q = p @ h[:2, :2].T
    q += h[:2, 2]
    s = p @ h[2, :2]
    s += h[2, 2]
    q /= s[:, None]
    q -= p
    q *= np.float32(1.0 / dt_s)
    return q


def derotate(field: FlowField, intrinsics: CameraIntrinsics, rates: BodyRates) -> FlowField:
    """``field`` with the rotational flow of ``rates`` removed; ``intrinsics`` at the field's
    resolution."""
    rot = rotational_flow_px_s(field.points_xy_px, intrinsics, rates, field.dt_s)
    return replace(field, flow_px_s=field.flow_px_s - rot)
