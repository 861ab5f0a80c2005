"""Removing the flow of the vehicle's own sidestep."""

import numpy as np

from vision.flow.base import grid_points
from vision.translation import CameraVelocity, forward_only_flow
from vision.types import CameraIntrinsics, FlowField

K = CameraIntrinsics.from_hfov(320, 200, 90.0)


def _field(velocity: CameraVelocity, inv_depth: np.ndarray, pts: np.ndarray) -> FlowField:
    x = (pts[:, 0] - K.cx_px) / K.fx_px
    y = (pts[:, 1] - K.cy_px) / K.fy_px
    u = inv_depth * K.fx_px * (x * velocity.forward_m_s - velocity.right_m_s)
    v = inv_depth * K.fy_px * (y * velocity.forward_m_s - velocity.down_m_s)
    flow = np.stack([u, v], axis=1).astype(np.float32)
    return FlowField(pts, flow, np.ones(len(pts), bool), 0.1, 0.0, (200, 320))


def test_sidestep_flow_is_removed_leaving_the_forward_flow():
    pts = grid_points((200, 320), 20)
    inv_depth = np.full(len(pts), 1 / 1.5, np.float32)  # walls 1.5 m away everywhere
    straight = _field(CameraVelocity(1.0, 0.0, 0.0), inv_depth, pts)
    sidestepping = CameraVelocity(1.0, 0.6, 0.0)
    out = forward_only_flow(_field(sidestepping, inv_depth, pts), K, sidestepping)
    keep = out.valid
    assert keep.mean() > 0.8
    np.testing.assert_allclose(out.flow_px_s[keep], straight.flow_px_s[keep], rtol=1e-3, atol=0.05)


def test_without_forward_motion_the_field_is_left_alone():
    pts = grid_points((200, 320), 40)
    f = _field(CameraVelocity(0.02, 0.5, 0.0), np.ones(len(pts), np.float32), pts)
    assert forward_only_flow(f, K, CameraVelocity(0.02, 0.5, 0.0)) is f
