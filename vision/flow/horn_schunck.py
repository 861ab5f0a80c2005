"""Horn-Schunck optical flow, coarse to fine with warping (Horn & Schunck 1981; the practice
of Sun, Roth & Black, "Secrets of optical flow estimation", CVPR 2010).

At each pyramid level, coarsest first, the second image is warped by the current flow
(bicubic, ``cv2.remap``) and Jacobi iterations solve the data term linearised around it:

    u <- u_avg - Ix (Ix u_avg + Iy v_avg + c) / (alpha^2 + Ix^2 + Iy^2),  c = It - Ix u0 - Iy v0

with u_avg the Horn-Schunck neighbourhood average (1/6 edges, 1/12 corners) and Ix, Iy the
mean of both images' gradients. A pixel the flow warps from outside the image has no data
term (only smoothness fills it in), and after each warp the flow is median filtered (5x5),
which removes the outliers the quadratic penalties leave (Sun et al. section 3.2). Intensities are
0-1, so ``alpha`` is in those units. The finest level is at most ``compute_width_px`` wide.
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
_MIN_LEVEL_PX = 10  # the coarsest level's shorter side is at least this


def _gradients(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central differences, (H, W) float32 each."""
    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=1, scale=0.5, borderType=_BORDER)
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=1, scale=0.5, borderType=_BORDER)
    return gx, gy


def _pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    pyr = [image]
    while len(pyr) < levels and min(pyr[-1].shape) >= 2 * _MIN_LEVEL_PX:
        pyr.append(cv2.pyrDown(pyr[-1], borderType=_BORDER))
    return pyr


class _Level:
    """One pyramid level's fixed parts (the pixel grid and the work arrays the iterations
    write into, so an iteration allocates nothing), kept for the next frame of this size."""

    def __init__(self, shape_hw: tuple[int, int]) -> None:
        h, w = shape_hw
        self.grid_x, self.grid_y = np.meshgrid(
            np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32)
        )
        self.work = [np.empty((h, w), np.float32) for _ in range(6)]

    def refine(
        self,
        a0: np.ndarray,
        g0: tuple[np.ndarray, np.ndarray],
        a1: np.ndarray,
        u: np.ndarray,
        v: np.ndarray,
        alpha: float,
        iterations: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One warp of ``a1`` toward ``a0`` (gradients ``g0``): ``iterations`` Jacobi steps
        from (u, v), then the median filter."""
        mx, my, ub, vb, t, tmp = self.work
        np.add(self.grid_x, u, out=mx)
        np.add(self.grid_y, v, out=my)
        warped = cv2.remap(a1, mx, my, cv2.INTER_CUBIC, borderMode=_BORDER)
        gx1, gy1 = _gradients(warped)
        ix = cv2.addWeighted(g0[0], 0.5, gx1, 0.5, 0.0)
        iy = cv2.addWeighted(g0[1], 0.5, gy1, 0.5, 0.0)
        c = warped - a0  # c = It - Ix u0 - Iy v0
        c -= ix * u
        c -= iy * v
        h, w = a0.shape
        outside = (mx < 0.0) | (mx > w - 1) | (my < 0.0) | (my > h - 1)
        ix[outside] = iy[outside] = c[outside] = 0.0  # warped from outside: smoothness only
        inv = 1.0 / (np.float32(alpha * alpha) + ix * ix + iy * iy)
        ix_n, iy_n = ix * inv, iy * inv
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
        return cv2.medianBlur(u, 5), cv2.medianBlur(v, 5)


class HornSchunck:
    name = "horn_schunck"

    def __init__(self, config: HornSchunckConfig, stride_px: int) -> None:
        self.config = config
        self._sampler = DenseSampler(stride_px)
        self._levels: dict[tuple[int, int], _Level] = {}

    def _level(self, shape_hw: tuple[int, int]) -> _Level:
        level = self._levels.get(shape_hw)
        if level is None:
            level = self._levels[shape_hw] = _Level(shape_hw)
        return level

    def _iterations(self, level: int) -> int:
        """Coarse levels are cheap (a quarter of the pixels per level), and Jacobi converges
        slowly, so they get ``coarse_iteration_factor`` times more iterations per level."""
        return round(self.config.iterations * self.config.coarse_iteration_factor**level)

    def _to_float(self, image: np.ndarray) -> np.ndarray:
        f = image.astype(np.float32) * np.float32(1.0 / 255.0)
        h, w = image.shape[:2]
        if w > self.config.compute_width_px:
            s = self.config.compute_width_px / w
            size = (self.config.compute_width_px, max(8, round(h * s)))
            f = cv2.resize(f, size, interpolation=cv2.INTER_AREA)
        return f

    def dense(self, prev: np.ndarray, curr: np.ndarray) -> np.ndarray:
        """(h, w, 2) float32 displacement at the compute resolution, in its pixels."""
        cfg = self.config
        pyr0 = _pyramid(self._to_float(prev), cfg.pyramid_levels)
        pyr1 = _pyramid(self._to_float(curr), len(pyr0))
        u = v = None
        for level in range(len(pyr0) - 1, -1, -1):
            a0 = pyr0[level]
            h, w = a0.shape
            if u is None:
                u = np.zeros((h, w), np.float32)
                v = np.zeros((h, w), np.float32)
            else:
                sx, sy = w / u.shape[1], h / u.shape[0]
                u = cv2.resize(u, (w, h), interpolation=cv2.INTER_LINEAR) * np.float32(sx)
                v = cv2.resize(v, (w, h), interpolation=cv2.INTER_LINEAR) * np.float32(sy)
            lv, g0 = self._level((h, w)), _gradients(a0)
            for _ in range(cfg.warps):
                u, v = lv.refine(a0, g0, pyr1[level], u, v, cfg.alpha, self._iterations(level))
        return np.dstack([u, v])

    def displacement(self, prev: np.ndarray, curr: np.ndarray) -> Displacement:
        flow = self.dense(prev, curr)
        scale = flow.shape[1] / prev.shape[1]
        return self._sampler.sample(flow, prev.shape[:2], scale=scale)

    def sample_grid(self, shape_hw: tuple[int, int]) -> np.ndarray:
        return self._sampler.grid(shape_hw)

    def sample_at(self, points_xy_px: np.ndarray | None) -> None:
        self._sampler.sample_at(points_xy_px)
