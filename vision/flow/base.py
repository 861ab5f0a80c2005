"""The optical-flow interface: a method maps two equal-size gray images to sampled displacements."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True, eq=False)
class Displacement:
    """``points_xy_px`` (N, 2) float32 in the earlier image; ``disp_px`` (N, 2) float32 pixels
    moved between the two images; ``valid`` (N,) bool."""

    points_xy_px: np.ndarray
    disp_px: np.ndarray
    valid: np.ndarray


class FlowMethod(Protocol):
    """A stateless two-image flow method. Images are (H, W) uint8 of equal shape.

    It samples its flow on a regular grid (``sample_grid``) unless given other points with
    ``sample_at`` (a distorted lens: the distorted positions of a regular grid of the ideal
    camera, so that the undistorted samples are evenly spread; ``None`` returns to the grid).
    """

    name: str

    def displacement(self, prev: np.ndarray, curr: np.ndarray) -> Displacement: ...

    def sample_grid(self, shape_hw: tuple[int, int]) -> np.ndarray: ...

    def sample_at(self, points_xy_px: np.ndarray | None) -> None: ...


def grid_points(shape_hw: tuple[int, int], spacing_px: int) -> np.ndarray:
    """(N, 2) float32 x, y of a regular grid, centred so margins are equal on both sides."""
    h, w = shape_hw
    nx, ny = max(1, w // spacing_px), max(1, h // spacing_px)
    x0 = (w - (nx - 1) * spacing_px - 1) / 2.0
    y0 = (h - (ny - 1) * spacing_px - 1) / 2.0
    xs = x0 + spacing_px * np.arange(nx, dtype=np.float32)
    ys = y0 + spacing_px * np.arange(ny, dtype=np.float32)
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], axis=1).astype(np.float32)


def _pixel_grid(shape_hw: tuple[int, int], stride_px: int):
    """Whole-pixel x, y indices of a centred grid of step ``stride_px``, and its slices."""
    h, w = shape_hw
    s = stride_px
    nx, ny = max(1, w // s), max(1, h // s)
    x0, y0 = (w - (nx - 1) * s - 1) // 2, (h - (ny - 1) * s - 1) // 2
    gx, gy = np.meshgrid(np.arange(nx) * s + x0, np.arange(ny) * s + y0)
    slices = (slice(y0, y0 + ny * s, s), slice(x0, x0 + nx * s, s))
    return gx.ravel(), gy.ravel(), slices


class DenseSampler:
    """Samples an (H, W, 2) dense flow on a regular pixel grid of step ``stride_px``, or at
    the pixels nearest the points given to :meth:`sample_at`.

    The grid sits on whole pixels, centred, so a full-resolution flow is sampled by slicing
    (a strided view, no gather); a lower-resolution flow (``scale`` < 1), or given points, by
    index.
    """

    def __init__(self, stride_px: int) -> None:
        self.stride_px = stride_px
        self._shape: tuple[int, int] | None = None
        self._points = np.empty((0, 2), np.float32)
        self._slices: tuple[slice, slice] | None = None
        self._iy = self._ix = np.empty(0, np.intp)
        self._custom: np.ndarray | None = None

    def sample_at(self, points_xy_px: np.ndarray | None) -> None:
        """Sample at the pixels nearest ``points_xy_px`` instead of the grid (``None``: grid)."""
        self._shape = None
        self._custom = (
            None if points_xy_px is None else np.rint(np.asarray(points_xy_px)).astype(np.intp)
        )

    def grid(self, shape_hw: tuple[int, int]) -> np.ndarray:
        """(N, 2) float32: the regular grid of ``shape_hw``."""
        ix, iy, _ = _pixel_grid(shape_hw, self.stride_px)
        return np.stack([ix, iy], axis=1).astype(np.float32)

    def points(self, shape_hw: tuple[int, int]) -> np.ndarray:
        if shape_hw != self._shape:
            h, w = shape_hw
            if self._custom is None:
                self._ix, self._iy, self._slices = _pixel_grid(shape_hw, self.stride_px)
            else:
                self._ix = np.clip(self._custom[:, 0], 0, w - 1)
                self._iy = np.clip(self._custom[:, 1], 0, h - 1)
                self._slices = None
            self._points = np.stack([self._ix, self._iy], axis=1).astype(np.float32)
            self._shape = shape_hw
        return self._points

    def sample(
        self, flow_hw2: np.ndarray, shape_hw: tuple[int, int], scale: float = 1.0
    ) -> Displacement:
        """``flow_hw2`` may be at a lower resolution (``scale`` = its size / image size)."""
        points = self.points(shape_hw)
        if scale == 1.0 and self._slices is not None:
            disp = flow_hw2[self._slices].reshape(-1, 2)
        else:
            fh, fw = flow_hw2.shape[:2]
            iy = np.minimum((self._iy * scale).astype(np.intp), fh - 1)
            ix = np.minimum((self._ix * scale).astype(np.intp), fw - 1)
            disp = flow_hw2[iy, ix] * np.float32(1.0 / scale)
        disp = np.ascontiguousarray(disp, dtype=np.float32)
        valid = np.isfinite(disp).all(axis=1)
        return Displacement(points, disp, valid)
