"""Configuration sections of the camera and the vision stage (``[camera]``, ``[vision]``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from beesight.config.errors import ConfigError
from beesight.config.schema import Section, setting
from beesight.vision.calibration import CameraModel, load_calibration, pinhole
from beesight.vision.types import CameraIntrinsics

FlowMethodName = Literal["lucas_kanade", "horn_schunck", "farneback", "dis"]


@dataclass(frozen=True)
class CameraConfig(Section):
    """The forward camera: resolution and horizontal field of view (pinhole, square pixels)."""

    width_px: int = setting(320, ge=16, le=4096)
    height_px: int = setting(200, ge=16, le=4096)
    hfov_deg: float = setting(90.0, gt=10.0, lt=170.0)
    fps: float = setting(10.0, gt=0.0, le=240.0)
    fourcc: str = setting(
        "MJPG", help="V4L2 pixel format asked of a device camera (4 characters; '' = leave it)"
    )
    calibration: str = setting(
        "",
        help="OpenCV or ROS calibration YAML (K and distortion; relative to the working "
        "directory); '' = pinhole from hfov_deg",
    )

    def validate(self) -> None:
        if self.fourcc and len(self.fourcc) != 4:
            raise ConfigError(
                f"must be 4 characters (e.g. MJPG, YUYV) or empty; got {self.fourcc!r}",
                key="fourcc",
            )
        if self.calibration:
            try:
                load_calibration(self.calibration)
            except ConfigError as exc:
                raise ConfigError(str(exc), key="calibration") from None

    def intrinsics(self) -> CameraIntrinsics:
        """The pinhole camera of ``[camera]`` (size and horizontal FOV, square pixels)."""
        return CameraIntrinsics.from_hfov(self.width_px, self.height_px, self.hfov_deg)

    def model(self) -> CameraModel:
        """The lens model the vision stage reads frames with: the calibration file's when one
        is given, else the pinhole of :meth:`intrinsics`."""
        if self.calibration:
            return load_calibration(self.calibration)
        return pinhole(self.intrinsics())


@dataclass(frozen=True)
class PreprocessConfig(Section):
    """Gray -> resize -> contrast stretch -> histogram equalisation -> blur; each switchable."""

    resize: bool = setting(True, help="resample to the working resolution")
    working_width_px: int = setting(320, ge=16, le=4096)
    working_height_px: int = setting(200, ge=16, le=4096)
    contrast_stretch: bool = setting(False)
    stretch_percentile: float = setting(
        1.0, ge=0.0, lt=50.0, help="percent of pixels clipped at each end"
    )
    equalization: Literal["none", "global", "clahe"] = setting("global")
    clahe_clip_limit: float = setting(2.0, gt=0.0, le=40.0)
    clahe_tile_grid: int = setting(8, ge=1, le=64)
    blur: bool = setting(False)
    blur_kernel_px: int = setting(3, ge=1, le=31)
    blur_sigma_px: float = setting(0.0, ge=0.0, le=10.0, help="0 derives sigma from the kernel")

    def validate(self) -> None:
        if self.blur_kernel_px % 2 == 0:
            raise ConfigError(f"must be odd; got {self.blur_kernel_px}", key="blur_kernel_px")


@dataclass(frozen=True)
class LucasKanadeConfig(Section):
    """Pyramidal LK on a regular grid with a forward-backward consistency check."""

    grid_spacing_px: int = setting(20, ge=2, le=200)
    window_px: int = setting(9, ge=3, le=61)
    pyramid_levels: int = setting(2, ge=0, le=6)
    max_iterations: int = setting(10, ge=1, le=100)
    epsilon_px: float = setting(0.03, gt=0.0, le=1.0)
    fb_max_error_px: float = setting(
        1.0, gt=0.0, le=20.0, help="forward-backward round-trip error that drops a track"
    )
    min_eigen_threshold: float = setting(
        1e-4, ge=0.0, le=1.0, help="cv2 minEigThreshold: untrackable points are dropped"
    )


@dataclass(frozen=True)
class HornSchunckConfig(Section):
    """Horn-Schunck with coarse-to-fine warping (intensities scaled to 0-1). The defaults are
    tuned on the Middlebury 2014 motorcycle pair (``beesight bench vision``), not on the
    synthetic shifts."""

    alpha: float = setting(0.04, gt=0.0, le=10.0, help="smoothness weight")
    iterations: int = setting(10, ge=1, le=1000, help="Jacobi iterations per warp and level")
    coarse_iteration_factor: float = setting(
        1.0, ge=1.0, le=4.0, help="iterations multiply by this per coarser level"
    )
    pyramid_levels: int = setting(6, ge=1, le=8, help="at most; the coarsest is >= 10 px")
    warps: int = setting(2, ge=1, le=10, help="re-linearisations per pyramid level")
    compute_width_px: int = setting(
        160, ge=16, le=4096, help="the finest level is at most this wide"
    )


@dataclass(frozen=True)
class FarnebackConfig(Section):
    """OpenCV's Farneback dense flow (cv2.calcOpticalFlowFarneback keyword arguments)."""

    pyr_scale: float = setting(0.5, gt=0.0, lt=1.0)
    levels: int = setting(3, ge=1, le=8)
    winsize: int = setting(15, ge=3, le=99)
    iterations: int = setting(3, ge=1, le=50)
    poly_n: Literal[5, 7] = setting(5)
    poly_sigma: float = setting(1.2, gt=0.0, le=5.0)


@dataclass(frozen=True)
class DisConfig(Section):
    """OpenCV's DIS dense flow."""

    preset: Literal["ultrafast", "fast", "medium"] = setting("ultrafast")


@dataclass(frozen=True)
class FlowConfig(Section):
    method: FlowMethodName = setting("lucas_kanade")
    dense_stride_px: int = setting(
        8, ge=1, le=64, help="sampling step of dense methods' flow for the regions"
    )
    lucas_kanade: LucasKanadeConfig = setting(LucasKanadeConfig())
    horn_schunck: HornSchunckConfig = setting(HornSchunckConfig())
    farneback: FarnebackConfig = setting(FarnebackConfig())
    dis: DisConfig = setting(DisConfig())


@dataclass(frozen=True)
class RegionsConfig(Section):
    """Left / Middle / Right split and the paper's trimmed-mean statistic."""

    split_fractions: tuple[float, ...] = setting((1 / 3, 1 / 3, 1 / 3), gt=0.0, lt=1.0, length=3)
    rows: tuple[float, ...] = setting(
        (0.0, 1.0), ge=0.0, le=1.0, length=2, help="vertical band used, as fractions of the height"
    )
    confidence_rows: tuple[float, ...] = setting(
        (0.5, 1.0),
        ge=0.0,
        le=1.0,
        length=2,
        help="vertical band whose texture and tracks give a region's confidence",
    )
    trim_count: int = setting(3, ge=0, le=1000, help="k largest and k smallest dropped")
    gain_per_px_s: float = setting(
        0.05, gt=0.0, le=100.0, help="scale from px/s to the fuzzy universe 0-10"
    )
    texture_full_scale: float = setting(
        6.0, gt=0.0, le=255.0, help="mean gradient (grey/px) at which texture confidence is 1"
    )
    min_valid_fraction: float = setting(
        0.2, ge=0.0, le=1.0, help="below this share of tracked samples confidence is 0"
    )

    def validate(self) -> None:
        if not math.isclose(sum(self.split_fractions), 1.0, abs_tol=1e-6):
            raise ConfigError(f"must sum to 1; got {self.split_fractions}", key="split_fractions")
        if self.rows[0] >= self.rows[1]:
            raise ConfigError(
                f"must be [top, bottom] with top < bottom; got {self.rows}", key="rows"
            )
        if self.confidence_rows[0] >= self.confidence_rows[1]:
            raise ConfigError(
                f"must be [top, bottom] with top < bottom; got {self.confidence_rows}",
                key="confidence_rows",
            )


@dataclass(frozen=True)
class DerotationConfig(Section):
    """Remove the rotational flow predicted from body rates (ATTITUDE) and intrinsics."""

    enabled: bool = setting(True)


@dataclass(frozen=True)
class SidestepCompensationConfig(Section):
    """Remove the flow of the vehicle's own sidestep (needs its velocity; see
    vision/translation.py). Without it center flying swings from wall to wall."""

    enabled: bool = setting(True)


@dataclass(frozen=True)
class VisionConfig(Section):
    preprocess: PreprocessConfig = setting(PreprocessConfig())
    flow: FlowConfig = setting(FlowConfig())
    regions: RegionsConfig = setting(RegionsConfig())
    derotation: DerotationConfig = setting(DerotationConfig())
    sidestep_compensation: SidestepCompensationConfig = setting(SidestepCompensationConfig())
