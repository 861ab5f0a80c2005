"""The small typed values that flow from the camera through vision to control.

Image coordinates: x to the right, y down, origin at the top-left pixel's centre.
Body frame: FRD (x forward, y right, z down), as the autopilot's ATTITUDE rates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from beesight.vision.ahead import AheadPoints

FUZZY_UNIVERSE_MAX = 10.0
"""The paper's 0-10 scale of the region flows, the fuzzy models' input universe."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of a forward-looking camera, in pixels."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float

    @classmethod
    def from_hfov(cls, width_px: int, height_px: int, hfov_deg: float) -> CameraIntrinsics:
        """Square pixels, principal point at the image centre."""
        fx = (width_px / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width_px, height_px, fx, fx, (width_px - 1) / 2.0, (height_px - 1) / 2.0)

    def scaled_to(self, width_px: int, height_px: int) -> CameraIntrinsics:
        """The same camera resampled to another resolution."""
        sx, sy = width_px / self.width_px, height_px / self.height_px
        return CameraIntrinsics(
            width_px,
            height_px,
            self.fx_px * sx,
            self.fy_px * sy,
            (self.cx_px + 0.5) * sx - 0.5,
            (self.cy_px + 0.5) * sy - 0.5,
        )

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan((self.width_px / 2.0) / self.fx_px))


@dataclass(frozen=True, eq=False)
class Frame:
    """One camera image: ``image`` is (H, W, 3) BGR or (H, W) gray uint8."""

    image: np.ndarray
    timestamp_s: float
    index: int = 0


@dataclass(frozen=True)
class BodyRates:
    """Body angular rates (FRD), as in MAVLink ATTITUDE rollspeed/pitchspeed/yawspeed."""

    roll_rad_s: float
    pitch_rad_s: float
    yaw_rad_s: float


@dataclass(frozen=True, eq=False)
class FlowField:
    """Optical flow between two frames, sampled at points.

    ``points_xy_px``: (N, 2) float32 sample positions in the earlier frame (working resolution).
    ``flow_px_s``: (N, 2) float32 image velocity (dx/dt, dy/dt).
    ``valid``: (N,) bool, False where the method could not track.
    """

    points_xy_px: np.ndarray
    flow_px_s: np.ndarray
    valid: np.ndarray
    dt_s: float
    timestamp_s: float
    image_size_hw: tuple[int, int]

    @property
    def flow_px_per_frame(self) -> np.ndarray:
        return self.flow_px_s * self.dt_s


@dataclass(frozen=True)
class RegionStats:
    """Flow statistics of one image region.

    ``magnitude_px_s``: trimmed mean of the valid flow magnitudes (k largest, k smallest dropped).
    ``scaled``: ``magnitude_px_s`` times the configured gain, saturated to the fuzzy universe 0-10.
    ``flow_x_px_s``: mean horizontal flow of the valid samples (signed; negative = leftward).
    ``valid_fraction``: share of the region's samples that were tracked.
    ``texture``: mean absolute intensity gradient of the raw gray image in the region (grey/px).
    ``confidence``: 0-1; low means "cannot see" (no texture or no tracks), not "far away".
    """

    magnitude_px_s: float
    scaled: float
    flow_x_px_s: float
    valid_fraction: float
    texture: float
    confidence: float
    n_used: int


@dataclass(frozen=True)
class RegionFlow:
    """Left / Middle / Right flow of one frame pair: the input of the fuzzy controllers."""

    left: RegionStats
    middle: RegionStats
    right: RegionStats
    timestamp_s: float
    dt_s: float
    derotated: bool
    # the camera's forward speed the flow was measured at (m/s), when the velocity was given
    forward_m_s: float | None = None
    # surface points measured ahead (vision.ahead.AheadPoints), when derotated with a velocity
    ahead: AheadPoints | None = None

    @property
    def confidence(self) -> float:
        """The lowest region confidence: the frame is only as trustworthy as its worst side."""
        return min(self.left.confidence, self.middle.confidence, self.right.confidence)
