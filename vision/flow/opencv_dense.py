"""OpenCV's dense methods (Farneback, DIS), sampled on a grid for the region statistics."""

from __future__ import annotations

import cv2
import numpy as np

from beesight.vision.config import DisConfig, FarnebackConfig
from beesight.vision.flow.base import DenseSampler, Displacement

_DIS_PRESETS = {
    "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}


class Farneback:
    name = "farneback"

    def __init__(self, config: FarnebackConfig, stride_px: int) -> None:
        self._params = {
            "pyr_scale": config.pyr_scale,
            "levels": config.levels,
            "winsize": config.winsize,
            "iterations": config.iterations,
            "poly_n": config.poly_n,
            "poly_sigma": config.poly_sigma,
            "flags": 0,
        }
        self._sampler = DenseSampler(stride_px)

    def dense(self, prev: np.ndarray, curr: np.ndarray) -> np.ndarray:
        """(H, W, 2) float32 displacement in pixels."""
        return cv2.calcOpticalFlowFarneback(prev, curr, None, **self._params)

    def displacement(self, prev: np.ndarray, curr: np.ndarray) -> Displacement:
        return self._sampler.sample(self.dense(prev, curr), prev.shape[:2])

    def sample_grid(self, shape_hw: tuple[int, int]) -> np.ndarray:
        return self._sampler.grid(shape_hw)

    def sample_at(self, points_xy_px: np.ndarray | None) -> None:
        self._sampler.sample_at(points_xy_px)


class Dis:
    name = "dis"

    def __init__(self, config: DisConfig, stride_px: int) -> None:
        self._dis = cv2.DISOpticalFlow_create(_DIS_PRESETS[config.preset])
        self._sampler = DenseSampler(stride_px)

    def dense(self, prev: np.ndarray, curr: np.ndarray) -> np.ndarray:
        return self._dis.calc(prev, curr, None)

    def displacement(self, prev: np.ndarray, curr: np.ndarray) -> Displacement:
        return self._sampler.sample(self.dense(prev, curr), prev.shape[:2])

    def sample_grid(self, shape_hw: tuple[int, int]) -> np.ndarray:
        return self._sampler.grid(shape_hw)

    def sample_at(self, points_xy_px: np.ndarray | None) -> None:
        self._sampler.sample_at(points_xy_px)
