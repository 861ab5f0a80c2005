"""Removal of the flow caused by the vehicle's own sidestep.

A sidestepping vehicle adds a horizontal flow everywhere (scaled by nearness) that raises the
flow on the side it moves away from and lowers it on the side it moves towards: fed to a
center-flying controller that is positive feedback, and the vehicle swings from wall to wall.
Given the camera's translational velocity T = (Tx right, Ty down, Tz forward) in m/s (from
the autopilot's velocity estimate), the translational flow at normalised image point (x, y)
is rho * (fx (x Tz - Tx), fy (y Tz - Ty)) with rho the inverse depth. Each vector gives a
least-squares rho; the flow reported is then what forward motion alone would have produced,
rho * (fx x Tz, fy y Tz): the flow the paper's robot, flying straight, would see.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from beesight.config.errors import RatesError
from beesight.vision.regions import trim_sorted
from beesight.vision.types import CameraIntrinsics, FlowField

MIN_FORWARD_M_S = 0.1


@dataclass(frozen=True)
class CameraVelocity:
    """Translational velocity in the camera frame derived from body FRD velocity:
    forward = body x, right = body y, down = body z."""

    forward_m_s: float
    right_m_s: float
    down_m_s: float


def check_velocity(v: CameraVelocity) -> None:
    for name in ("forward_m_s", "right_m_s", "down_m_s"):
        value = getattr(v, name)
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise RatesError(f"velocity {name} must be a finite number; got {value!r}")


def forward_only_flow(
    field: FlowField, intrinsics: CameraIntrinsics, velocity: CameraVelocity
) -> FlowField:
    """``field`` (derotated) with the sidestep's flow removed; unchanged when the vehicle is
    barely moving forward (then nearness cannot be separated from the sidestep)."""
    check_velocity(velocity)
    tz, tx, ty = velocity.forward_m_s, velocity.right_m_s, velocity.down_m_s
    if tz < MIN_FORWARD_M_S:
        return field
    p = field.points_xy_px
    fx, fy = np.float32(intrinsics.fx_px), np.float32(intrinsics.fy_px)
    x = (p[:, 0] - np.float32(intrinsics.cx_px)) / fx
    y = (p[:, 1] - np.float32(intrinsics.cy_px)) / fy
    au = fx * (x * np.float32(tz) - np.float32(tx))
    av = fy * (y * np.float32(tz) - np.float32(ty))
    norm2 = au * au + av * av
    f = field.flow_px_s
    rho = (f[:, 0] * au + f[:, 1] * av) / np.maximum(norm2, np.float32(1e-6))
    np.maximum(rho, 0.0, out=rho)
    out = np.empty_like(f)
    out[:, 0] = rho * fx * x * np.float32(tz)
    out[:, 1] = rho * fy * y * np.float32(tz)
    # near the focus of expansion the translational flow is tiny and rho meaningless
    valid = field.valid & (norm2 > np.float32((0.05 * intrinsics.fx_px * tz) ** 2))
    return replace(field, flow_px_s=out, valid=valid)


def time_to_contact_s(
    field: FlowField, intrinsics: CameraIntrinsics, use: np.ndarray, trim_count: int
) -> float:
    """Time until the camera reaches what the ``use`` samples see, from forward-only flow.

    For forward translation each vector is rho * Tz * (dx, dy) (offset from the principal
    point), so its radial part over its radius squared is 1 / time to contact at that point.
    Only samples above the principal point count: below it a level camera sees the ground
    it flies over, which is close but never ahead. The paper's trimmed mean (``trim_count``
    largest and smallest dropped) of the upper half of those values: the nearer part of what
    is ahead decides. Samples within 10% of the focal length of the principal point carry too
    little flow to use. ``inf`` when nothing usable is seen or nothing is approaching.
    """
    p = field.points_xy_px
    dx = p[:, 0] - np.float32(intrinsics.cx_px)
    dy = p[:, 1] - np.float32(intrinsics.cy_px)
    r2 = dx * dx + dy * dy
    ok = use & field.valid & (dy < 0.0) & (r2 > np.float32((0.1 * intrinsics.fx_px) ** 2))
    f = field.flow_px_s[ok]
    inverse = np.sort((f[:, 0] * dx[ok] + f[:, 1] * dy[ok]) / r2[ok])
    if inverse.size <= 2 * trim_count + 4:
        return math.inf
    kept = trim_sorted(inverse, trim_count)
    rate = float(kept[kept.size // 2 :].mean())
    return 1.0 / rate if rate > 1e-3 else math.inf
