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
    """A stateless two-image flow method. Images are (H, W) uint8 of equal shape."""

    name: str

    def displacement(self, prev: np.ndarray, curr: np.ndarray) -> Displacement: ...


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


class DenseSampler:
    """Samples an (H, W, 2) dense flow on a regular pixel grid of step ``stride_px``.

    The grid sits on whole pixels, centred, so a full-resolution flow is sampled by slicing
    (a strided view, no gather); a lower-resolution flow (``scale`` < 1) by index.
    """

    def __init__(self, stride_px: int) -> None:
        self.stride_px = stride_px
        self._shape: tuple[int, int] | None = None
        self._points = np.empty((0, 2), np.float32)
        self._slices: tuple[slice, slice] = (slice(0), slice(0))
        self._iy = self._ix = np.empty(0, np.intp)

    def points(self, shape_hw: tuple[int, int]) -> np.ndarray:
        if shape_hw != self._shape:
            h, w = shape_hw
            s = self.stride_px
            nx, ny = max(1, w // s), max(1, h // s)
            x0, y0 = (w - (nx - 1) * s - 1) // 2, (h - (ny - 1) * s - 1) // 2
            xs = np.arange(nx) * s + x0
            ys = np.arange(ny) * s + y0
            gx, gy = np.meshgrid(xs, ys)
            self._ix, self._iy = gx.ravel(), gy.ravel()
            self._points = np.stack([self._ix, self._iy], axis=1).astype(np.float32)
            self._slices = (slice(y0, y0 + ny * s, s), slice(x0, x0 + nx * s, s))
            self._shape = shape_hw
        return self._points

    def sample(
        self, flow_hw2: np.ndarray, shape_hw: tuple[int, int], scale: float = 1.0
    ) -> Displacement:
        """``flow_hw2`` may be at a lower resolution (``scale`` = its size / image size)."""
        points = self.points(shape_hw)
        if scale == 1.0:
            disp = flow_hw2[self._slices].reshape(-1, 2)
        else:
            fh, fw = flow_hw2.shape[:2]
            iy = np.minimum((self._iy * scale).astype(np.intp), fh - 1)
            ix = np.minimum((self._ix * scale).astype(np.intp), fw - 1)
            disp = flow_hw2[iy, ix] * np.float32(1.0 / scale)
        disp = np.ascontiguousarray(disp, dtype=np.float32)
        valid = np.isfinite(disp).all(axis=1)
        return Displacement(points, disp, valid)
