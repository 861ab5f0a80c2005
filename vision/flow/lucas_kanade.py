"""Pyramidal Lucas-Kanade on a regular grid, with a forward-backward consistency check."""

from __future__ import annotations

import cv2
import numpy as np

from beesight.vision.config import LucasKanadeConfig
from beesight.vision.flow.base import Displacement, grid_points


class LucasKanade:
    """Tracks a fixed grid from ``prev`` to ``curr`` and back; a track is valid when both
    directions converge and the round trip returns within ``fb_max_error_px``."""

    name = "lucas_kanade"

    def __init__(self, config: LucasKanadeConfig) -> None:
        self.config = config
        self._lk_params = {
            "winSize": (config.window_px, config.window_px),
            "maxLevel": config.pyramid_levels,
            "criteria": (
                cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS,
                config.max_iterations,
                config.epsilon_px,
            ),
            "minEigThreshold": config.min_eigen_threshold,
        }
        self._shape: tuple[int, int] | None = None
        self._points_flat = np.empty((0, 2), np.float32)
        self._points = np.empty((0, 1, 2), np.float32)
        self._custom: np.ndarray | None = None

    def sample_grid(self, shape_hw: tuple[int, int]) -> np.ndarray:
        return grid_points(shape_hw, self.config.grid_spacing_px)

    def sample_at(self, points_xy_px: np.ndarray | None) -> None:
        self._shape = None
        self._custom = None if points_xy_px is None else np.asarray(points_xy_px, np.float32)

    def _grid(self, shape_hw: tuple[int, int]) -> np.ndarray:
        """(N, 1, 2) grid, as cv2 wants it; the same (N, 2) array is returned in results so
        that downstream caches keyed on it hold."""
        if shape_hw != self._shape:
            self._shape = shape_hw
            custom = self._custom
            self._points_flat = (
                np.ascontiguousarray(custom)
                if custom is not None
                else grid_points(shape_hw, self.config.grid_spacing_px)
            )
            self._points = self._points_flat.reshape(-1, 1, 2)
        return self._points

    def displacement(self, prev: np.ndarray, curr: np.ndarray) -> Displacement:
        p0 = self._grid(prev.shape[:2])
        p1, st_fwd, _ = cv2.calcOpticalFlowPyrLK(prev, curr, p0, None, **self._lk_params)
        p0_back, st_back, _ = cv2.calcOpticalFlowPyrLK(curr, prev, p1, None, **self._lk_params)
        fb_err_sq = ((p0_back - p0) ** 2).sum(axis=2).ravel()
        h, w = prev.shape[:2]
        x1, y1 = p1[:, 0, 0], p1[:, 0, 1]
        inside = (x1 >= 0) & (x1 <= w - 1) & (y1 >= 0) & (y1 <= h - 1)
        valid = (
            (st_fwd.ravel() == 1)
            & (st_back.ravel() == 1)
            & (fb_err_sq <= self.config.fb_max_error_px**2)
            & inside
        )
        disp = (p1 - p0).reshape(-1, 2)
        return Displacement(self._points_flat, disp, valid)
