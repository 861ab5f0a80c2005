"""Horn-Schunck optical flow with coarse-to-fine warping, vectorised with OpenCV and numpy.

Plain Horn-Schunck linearises brightness constancy around zero motion and fails above about
1 px/frame. Here the flow is estimated on an image pyramid from coarse to fine; at each level
the second image is warped by the current estimate (cv2.remap) and the classic Jacobi
iterations solve for the full flow with the data term linearised around that estimate:

    u <- u_avg - Ix * (Ix (u_avg - u0) + Iy (v_avg - v0) + It) / (alpha^2 + Ix^2 + Iy^2)

with u_avg the Horn-Schunck neighbourhood average (1/6 edges, 1/12 corners).
Intensities are scaled to 0-1, so ``alpha`` is in those units.
"""

from __future__ import annotations

import cv2
import numpy as np

from beesight.vision.config import HornSchunckConfig
from beesight.vision.flow.base import DenseSampler, Displacement

_AVERAGE_KERNEL = np.array(
    [[1 / 12, 1 / 6, 1 / 12], [1 / 6, 0.0, 1 / 6], [1 / 12, 1 / 6, 1 / 12]], dtype=np.float32
)
_BORDER = cv2.BORDER_REPLICATE


def _gradients(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central differences, (H, W) float32 each."""
    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=1, scale=0.5, borderType=_BORDER)
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=1, scale=0.5, borderType=_BORDER)
    return gx, gy


def _pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    pyr = [image]
    for _ in range(levels - 1):
        if min(pyr[-1].shape) < 16:
            break
        pyr.append(cv2.pyrDown(pyr[-1], borderType=_BORDER))
    return pyr


def _refine(
    a0: np.ndarray,
    a1: np.ndarray,
    u0: np.ndarray,
    v0: np.ndarray,
    grid: tuple[np.ndarray, np.ndarray],
    alpha: float,
    iterations: int,
) -> tuple[np.ndarray, np.ndarray]:
    """One warp: Jacobi iterations for the flow from a0 to a1 linearised around (u0, v0)."""
    warped = cv2.remap(a1, grid[0] + u0, grid[1] + v0, cv2.INTER_LINEAR, borderMode=_BORDER)
    gx0, gy0 = _gradients(a0)
    gx1, gy1 = _gradients(warped)
    ix = 0.5 * (gx0 + gx1)
    iy = 0.5 * (gy0 + gy1)
    inv_denom = 1.0 / (alpha * alpha + ix * ix + iy * iy)
    c = (warped - a0) - ix * u0 - iy * v0
    ix_n = ix * inv_denom
    iy_n = iy * inv_denom
    u, v = u0.copy(), v0.copy()
    ub = np.empty_like(u)
    vb = np.empty_like(v)
    t = np.empty_like(u)
    tmp = np.empty_like(u)
    for _ in range(iterations):
        cv2.filter2D(u, -1, _AVERAGE_KERNEL, dst=ub, borderType=_BORDER)
        cv2.filter2D(v, -1, _AVERAGE_KERNEL, dst=vb, borderType=_BORDER)
        np.multiply(ix, ub, out=t)
        np.multiply(iy, vb, out=tmp)
        t += tmp
        t += c
        np.multiply(ix_n, t, out=tmp)
        np.subtract(ub, tmp, out=u)
        np.multiply(iy_n, t, out=tmp)
        np.subtract(vb, tmp, out=v)
    return u, v


class HornSchunck:
    name = "horn_schunck"

    def __init__(self, config: HornSchunckConfig, stride_px: int) -> None:
        self.config = config
        self._sampler = DenseSampler(stride_px)
        self._grids: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def _grid(self, shape_hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        grid = self._grids.get(shape_hw)
        if grid is None:
            h, w = shape_hw
            gx, gy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
            grid = self._grids[shape_hw] = (gx, gy)
        return grid

    def _iterations(self, level: int) -> int:
        """Coarse levels are cheap (a quarter of the pixels per level), and Jacobi converges
        slowly, so they get ``coarse_iteration_factor`` times more iterations per level."""
        return round(self.config.iterations * self.config.coarse_iteration_factor**level)

    def _to_float(self, image: np.ndarray) -> np.ndarray:
        f = image.astype(np.float32) * np.float32(1.0 / 255.0)
        s = self.config.compute_scale
        if s < 1.0:
            h, w = image.shape[:2]
            size = (max(8, round(w * s)), max(8, round(h * s)))
            f = cv2.resize(f, size, interpolation=cv2.INTER_AREA)
        return f

    def dense(self, prev: np.ndarray, curr: np.ndarray) -> np.ndarray:
        """(h, w, 2) float32 displacement at the compute resolution, in its pixels."""
        cfg = self.config
        pyr0 = _pyramid(self._to_float(prev), cfg.pyramid_levels)
        pyr1 = _pyramid(self._to_float(curr), cfg.pyramid_levels)
        u = v = None
        for level in range(len(pyr0) - 1, -1, -1):
            a0, a1 = pyr0[level], pyr1[level]
            h, w = a0.shape
            if u is None:
                u = np.zeros((h, w), np.float32)
                v = np.zeros((h, w), np.float32)
            else:
                sx, sy = w / u.shape[1], h / u.shape[0]
                u = cv2.resize(u, (w, h), interpolation=cv2.INTER_LINEAR) * np.float32(sx)
                v = cv2.resize(v, (w, h), interpolation=cv2.INTER_LINEAR) * np.float32(sy)
            grid = self._grid((h, w))
            for _ in range(cfg.warps):
                u, v = _refine(a0, a1, u, v, grid, cfg.alpha, self._iterations(level))
        return np.dstack([u, v])

    def displacement(self, prev: np.ndarray, curr: np.ndarray) -> Displacement:
        flow = self.dense(prev, curr)
        scale = flow.shape[1] / prev.shape[1]
        return self._sampler.sample(flow, prev.shape[:2], scale=scale)

    def sample_grid(self, shape_hw: tuple[int, int]) -> np.ndarray:
        return self._sampler.grid(shape_hw)

    def sample_at(self, points_xy_px: np.ndarray | None) -> None:
        self._sampler.sample_at(points_xy_px)
