"""Vision stage: camera frames to Left / Middle / Right optical flow (paper, II.E)."""

from vision.config import CameraConfig, VisionConfig
from vision.errors import BeesightError, ConfigError, FrameError, RatesError
from vision.pipeline import FlowEstimator, VisionPipeline
from vision.types import (
    BodyRates,
    CameraIntrinsics,
    FlowField,
    Frame,
    RegionFlow,
    RegionStats,
)

__all__ = [
    "BeesightError",
    "BodyRates",
    "CameraConfig",
    "CameraIntrinsics",
    "ConfigError",
    "FlowEstimator",
    "FlowField",
    "Frame",
    "FrameError",
    "RatesError",
    "RegionFlow",
    "RegionStats",
    "VisionConfig",
    "VisionPipeline",
]
