"""Flow accuracy on a real image pair with ground truth: the Middlebury 2014 "motorcycle"
stereo pair that scikit-image ships (``skimage.data.stereo_motorcycle``, no download).

The pair is rectified, so the true flow from the left image to the right is (-disparity, 0).
Both images are converted to grey and downscaled (area averaging) to a width; the disparity
map is resampled by nearest neighbour and scaled with it, and pixels without a disparity
(occluded or unmatched: ``inf``) are left out. At 80 px wide the flow is ~4 px (0.9-6 px), as
in flight at 320x200. The figure is the median end-point error over the pixels with truth;
sparse methods are scored at the points they tracked.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

WIDTHS_PX = (80, 160, 320)


@dataclass(frozen=True)
class TruthPair:
    first: np.ndarray  # (H, W) uint8 grey, the left image
    second: np.ndarray  # the right image
    flow_px: np.ndarray  # (H, W, 2) float32 true flow from first to second
    valid: np.ndarray  # (H, W) bool: pixels with truth


def motorcycle(width_px: int) -> TruthPair:
    from skimage import data

    left, right, disparity = data.stereo_motorcycle()
    s = width_px / left.shape[1]
    size = (width_px, round(left.shape[0] * s))

    def grey(rgb: np.ndarray) -> np.ndarray:
        return cv2.resize(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), size, interpolation=cv2.INTER_AREA)

    d = np.where(np.isfinite(disparity), disparity, np.nan).astype(np.float32)
    d = cv2.resize(d, size, interpolation=cv2.INTER_NEAREST)
    valid = np.isfinite(d)
    flow = np.zeros((size[1], size[0], 2), np.float32)
    flow[..., 0] = -np.where(valid, d, 0.0) * np.float32(s)
    return TruthPair(grey(left), grey(right), flow, valid)


def dense_epe_px(flow_px: np.ndarray, pair: TruthPair) -> float:
    """Median end-point error of a dense flow, upsampled first if computed smaller."""
    h, w = pair.valid.shape
    if flow_px.shape[:2] != (h, w):
        scale = np.float32(w / flow_px.shape[1])
        flow_px = cv2.resize(flow_px, (w, h), interpolation=cv2.INTER_LINEAR) * scale
    err = np.linalg.norm(flow_px - pair.flow_px, axis=2)
    return float(np.median(err[pair.valid]))


def method_epe_px(method, pair: TruthPair) -> float:
    """A beesight flow method's median EPE: dense ones over every pixel with truth, sparse
    ones (Lucas-Kanade) at the points they tracked."""
    if hasattr(method, "dense"):
        return dense_epe_px(method.dense(pair.first, pair.second), pair)
    disp = method.displacement(pair.first, pair.second)
    h, w = pair.valid.shape
    p = np.rint(disp.points_xy_px).astype(int)
    x, y = p[:, 0].clip(0, w - 1), p[:, 1].clip(0, h - 1)
    ok = disp.valid & pair.valid[y, x]
    if not ok.any():
        return float("nan")
    return float(np.median(np.linalg.norm(disp.disp_px[ok] - pair.flow_px[y[ok], x[ok]], axis=1)))


def dis_medium_epe_px(pair: TruthPair) -> float:
    """The peer: OpenCV's DIS with its "medium" preset, on the same pair."""
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    return dense_epe_px(dis.calc(pair.first, pair.second, None), pair)


__all__ = [
    "WIDTHS_PX",
    "TruthPair",
    "dense_epe_px",
    "dis_medium_epe_px",
    "method_epe_px",
    "motorcycle",
]
