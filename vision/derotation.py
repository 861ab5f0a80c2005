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

from beesight.config.errors import RatesError
from beesight.vision.types import BodyRates, CameraIntrinsics, FlowField


def check_rates(rates: BodyRates) -> None:
    for name in ("roll_rad_s", "pitch_rad_s", "yaw_rad_s"):
        value = getattr(rates, name)
        is_number = isinstance(value, int | float) and not isinstance(value, bool)
        if not is_number or not math.isfinite(value):
            raise RatesError(f"body rate {name} must be a finite number; got {value!r}")


def camera_rotation(rates: BodyRates, dt_s: float) -> np.ndarray:
    """3x3 rotation of the camera over ``dt_s`` at constant ``rates`` (Rodrigues' formula)."""
    wx, wy, wz = rates.pitch_rad_s * dt_s, rates.yaw_rad_s * dt_s, rates.roll_rad_s * dt_s
    theta = math.sqrt(wx * wx + wy * wy + wz * wz)
    if theta < 1e-12:
        return np.eye(3)
    kx, ky, kz = wx / theta, wy / theta, wz / theta
    s, c = math.sin(theta), 1.0 - math.cos(theta)
    return np.array(
        [
            [1.0 - c * (ky * ky + kz * kz), c * kx * ky - s * kz, c * kx * kz + s * ky],
            [c * kx * ky + s * kz, 1.0 - c * (kx * kx + kz * kz), c * ky * kz - s * kx],
            [c * kx * kz - s * ky, c * ky * kz + s * kx, 1.0 - c * (kx * kx + ky * ky)],
        ]
    )


def _camera_matrices(intrinsics: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    fx, fy, cx, cy = intrinsics.fx_px, intrinsics.fy_px, intrinsics.cx_px, intrinsics.cy_px
    k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    k_inv = np.array([[1.0 / fx, 0.0, -cx / fx], [0.0, 1.0 / fy, -cy / fy], [0.0, 0.0, 1.0]])
    return k, k_inv


class Derotator:
    """Rotational flow for one camera; holds K and K^-1 so the per-frame cost is one 3x3
    product and one pass over the points."""

    def __init__(self, intrinsics: CameraIntrinsics) -> None:
        self.intrinsics = intrinsics
        self._k, self._k_inv = _camera_matrices(intrinsics)

    def rotational_flow_px_s(
        self, points_xy_px: np.ndarray, rates: BodyRates, dt_s: float
    ) -> np.ndarray:
        """(N, 2) float32 mean image velocity (px/s) over ``dt_s`` that rotation at ``rates``
        causes at ``points_xy_px`` (positions in the earlier frame)."""
        check_rates(rates)
        h = (self._k @ camera_rotation(rates, dt_s).T @ self._k_inv).astype(np.float32)
        p = points_xy_px
        q = p @ h[:2, :2].T
        q += h[:2, 2]
        s = p @ h[2, :2]
        s += h[2, 2]
        q /= s[:, None]
        q -= p
        q *= np.float32(1.0 / dt_s)
        return q

    def __call__(self, field: FlowField, rates: BodyRates) -> FlowField:
        """``field`` with the rotational flow of ``rates`` removed (intrinsics at the field's
        resolution)."""
        rot = self.rotational_flow_px_s(field.points_xy_px, rates, field.dt_s)
        return replace(field, flow_px_s=field.flow_px_s - rot)


def rotational_flow_px_s(
    points_xy_px: np.ndarray, intrinsics: CameraIntrinsics, rates: BodyRates, dt_s: float
) -> np.ndarray:
    """One-off form of :meth:`Derotator.rotational_flow_px_s`."""
    return Derotator(intrinsics).rotational_flow_px_s(points_xy_px, rates, dt_s)


def derotate(field: FlowField, intrinsics: CameraIntrinsics, rates: BodyRates) -> FlowField:
    """One-off form of :meth:`Derotator.__call__`."""
    return Derotator(intrinsics)(field, rates)
