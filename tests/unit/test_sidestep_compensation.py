"""Removing the flow of the vehicle's own sidestep."""

import math

import numpy as np
import pytest

from beesight.vision.flow.base import grid_points
from beesight.vision.translation import CameraVelocity, forward_only_flow, time_to_contact_s
from beesight.vision.types import CameraIntrinsics, FlowField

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


def test_time_to_contact_of_a_wall_ahead_while_sidestepping():
    pts = grid_points((200, 320), 20)
    inv_depth = np.full(len(pts), 1 / 2.4, np.float32)  # a wall 2.4 m straight ahead
    moving = CameraVelocity(1.2, 0.5, 0.0)
    out = forward_only_flow(_field(moving, inv_depth, pts), K, moving)
    middle = np.abs(pts[:, 0] - K.cx_px) < 53
    assert time_to_contact_s(out, K, middle, 3) == pytest.approx(2.0, rel=0.01)


def test_the_nearer_part_ahead_decides_and_the_ground_does_not_count():
    pts = grid_points((200, 320), 20)
    y = pts[:, 1] - K.cy_px
    # a far wall (10 m) with a pillar 3 m away covering part of it; the ground below at 0.8 m
    inv_depth = np.where(np.abs(pts[:, 0] - 170) < 25, 1 / 3.0, 1 / 10.0).astype(np.float32)
    inv_depth[y > 0] = 1 / 0.8
    moving = CameraVelocity(1.0, 0.0, 0.0)
    f = _field(moving, inv_depth, pts)
    middle = np.abs(pts[:, 0] - K.cx_px) < 53
    ttc = time_to_contact_s(f, K, middle, 3)
    assert 2.5 < ttc < 5.0, "the pillar, not the far wall (10 s) nor the ground (0.8 s)"


def test_nothing_approaching_or_nothing_seen_is_no_contact():
    pts = grid_points((200, 320), 20)
    f = _field(CameraVelocity(1.0, 0.0, 0.0), np.zeros(len(pts), np.float32), pts)
    assert time_to_contact_s(f, K, np.ones(len(pts), bool), 3) == math.inf
    f = FlowField(f.points_xy_px, f.flow_px_s, np.zeros(len(pts), bool), 0.1, 0.0, (200, 320))
    assert time_to_contact_s(f, K, np.ones(len(pts), bool), 3) == math.inf
