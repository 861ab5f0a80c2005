"""Frame conventions, in one place: every stage and the harness rotate with these.

- World: local NED (x north, y east, z down), metres, origin on the ground at the world's
  origin. World files give horizontal positions as (north, east) and heights as metres up.
- Body: FRD (x forward, y right, z down). Attitude as roll, pitch, yaw (ZYX Euler, radians),
  as MAVLink's ATTITUDE: R_world_from_body = Rz(yaw) Ry(pitch) Rx(roll).
- Camera (OpenCV): x right, y down, z forward; a forward camera has x_cam = y_body,
  y_cam = z_body, z_cam = x_body.
- Foxglove / ROS (the telemetry's 3-D view): FLU, x north, y west, z up (REP 103's axes with
  x on north), so a NED yaw turns the other way about z.
"""

from __future__ import annotations

import math

import numpy as np

CAMERA_FROM_BODY = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def rotation_world_from_body(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """3x3 R such that v_world = R v_body (ZYX Euler)."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def euler_from_rotation(r: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a world-from-body rotation matrix."""
    pitch = -math.asin(max(-1.0, min(1.0, r[2, 0])))
    roll = math.atan2(r[2, 1], r[2, 2])
    yaw = math.atan2(r[1, 0], r[0, 0])
    return roll, pitch, yaw


def wrap_pi(angle_rad: float) -> float:
    """``angle_rad`` wrapped to (-pi, pi]."""
    a = math.fmod(angle_rad + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def body_to_world_yaw_only(forward: float, right: float, yaw_rad: float) -> tuple[float, float]:
    """(north, east) of a horizontal body vector rotated by yaw alone (as autopilots do for
    BODY_NED / BODY_OFFSET_NED velocity targets)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return c * forward - s * right, s * forward + c * right


def flu_from_ned(north_m: float, east_m: float, down_m: float) -> tuple[float, float, float]:
    """A NED position as FLU (x north, y west, z up), m."""
    return north_m, -east_m, -down_m


def flu_quaternion_from_ned_yaw(yaw_rad: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a NED heading (from north, clockwise seen from above) in FLU."""
    return 0.0, 0.0, math.sin(-yaw_rad / 2), math.cos(-yaw_rad / 2)
