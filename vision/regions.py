"""Left / Middle / Right region statistics: the paper's trimmed mean, scaled to 0-10."""

from __future__ import annotations

import numpy as np

from beesight.vision.config import RegionsConfig
from beesight.vision.types import FUZZY_UNIVERSE_MAX, FlowField, RegionFlow, RegionStats


def trimmed_means(
    values: np.ndarray, group: np.ndarray, n_groups: int, k: int, nonnegative: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's trimmed mean of each group, and each group's count: per group ``g`` in
    ``0..n_groups-1``, the mean of ``values[group == g]`` without its k largest and k
    smallest (NaN when it has fewer than 2k+1); ``group == n_groups`` marks values to ignore.
    All groups at once, which is what keeps the per-frame path cheap: one sort by (group,
    value), then each trimmed sum is a difference of one cumulative sum. ``nonnegative``:
    the caller knows no value is negative (magnitudes), which saves a pass."""
    counts = np.bincount(group, minlength=n_groups + 1)
    starts = np.concatenate(([0], np.cumsum(counts)))
    # sort by (group, value) at once: offset each group beyond the values' whole range
    if not values.size:
        offset = 1.0
    elif nonnegative:
        offset = float(values.max()) + 1.0
    else:
        offset = 2.0 * max(float(values.max()), -float(values.min())) + 1.0
    key = np.sort(group * offset + values)
    csum = np.concatenate(([0.0], np.cumsum(key)))
    out = np.full(n_groups, np.nan)
    for g in range(n_groups):
        n = int(counts[g])
        if n > 2 * k:
            lo, hi = starts[g] + k, starts[g] + n - k
            out[g] = (float(csum[hi] - csum[lo]) - (n - 2 * k) * g * offset) / (n - 2 * k)
    return out, counts[:n_groups]


def trimmed_mean(values: np.ndarray, k: int) -> float:
    """Mean of ``values`` without its k largest and k smallest; NaN when fewer than 2k+1."""
    return float(trimmed_means(values, np.zeros(values.shape[0], np.intp), 1, k)[0][0])


def trim_sorted(sorted_values: np.ndarray, k: int) -> np.ndarray:
    """Ascending ``sorted_values`` without the k smallest and k largest (the paper's trim)."""
    return sorted_values[k : sorted_values.size - k]


def scale_to_universe(magnitude_px_s: float, gain_per_px_s: float) -> float:
    """``magnitude * gain`` saturated to [0, 10]; NaN (no estimate) maps to 0."""
    if not np.isfinite(magnitude_px_s):
        return 0.0
    return float(min(FUZZY_UNIVERSE_MAX, max(0.0, magnitude_px_s * gain_per_px_s)))


def column_bounds(width_px: int, split_fractions: tuple[float, ...]) -> np.ndarray:
    """Pixel x boundaries [0, b1, b2, W] of the three regions."""
    edges = np.concatenate([[0.0], np.cumsum(split_fractions)]) * width_px
    edges[-1] = width_px
    return edges


def _stats(
    magnitude: float,
    flow_x_sum: float,
    n_valid: int,
    n_samples: int,
    tracked_in_band: float,
    texture: float,
    cfg: RegionsConfig,
) -> RegionStats:
    """``tracked_in_band``: the share of the region's samples within ``confidence_rows`` that
    tracked; with ``texture`` (mean gradient over those rows), the region's confidence."""
    valid_fraction = n_valid / n_samples if n_samples else 0.0
    texture_conf = min(1.0, texture / cfg.texture_full_scale)
    tracked_conf = tracked_in_band if tracked_in_band >= cfg.min_valid_fraction else 0.0
    finite = magnitude == magnitude
    return RegionStats(
        magnitude_px_s=magnitude if finite else 0.0,
        scaled=scale_to_universe(magnitude, cfg.gain_per_px_s),
        flow_x_px_s=flow_x_sum / n_valid if n_valid else 0.0,
        valid_fraction=valid_fraction,
        texture=texture,
        confidence=tracked_conf * texture_conf if finite else 0.0,
        n_used=max(0, n_valid - 2 * cfg.trim_count),
    )


class RegionSplitter:
    """Assigns flow samples to Left / Middle / Right and computes :class:`RegionFlow`.

    Flow methods sample a fixed grid, so the assignment is cached for the last points array
    (by identity) and image size; otherwise pure. All three regions are reduced together:
    :func:`trimmed_means`.
    """

    def __init__(self, config: RegionsConfig) -> None:
        self.config = config
        self._points: np.ndarray | None = None
        self._size_hw: tuple[int, int] = (0, 0)
        self._region_of = np.empty(0, np.intp)
        self._n_samples = np.zeros(3, np.intp)
        self._conf_region_of = np.empty(0, np.intp)
        self._n_conf_samples = np.zeros(3, np.intp)
        self._column_edges = np.zeros(4, np.intp)

    def _assign(self, points_xy_px: np.ndarray, size_hw: tuple[int, int]) -> None:
        cfg = self.config
        h, w = size_hw
        x, y = points_xy_px[:, 0], points_xy_px[:, 1]
        # undistorted samples of a wide lens may fall outside the pinhole image: not in any region
        in_band = (y >= cfg.rows[0] * h) & (y < cfg.rows[1] * h) & (x >= 0.0) & (x < w)
        edges = column_bounds(w, cfg.split_fractions)
        region_of = np.searchsorted(edges[1:-1], x, side="right")
        region_of[~in_band] = 3  # outside the band: never used
        self._region_of = region_of
        self._n_samples = np.bincount(region_of, minlength=4)[:3]
        lo, hi = cfg.confidence_rows
        conf_of = np.where((y >= lo * h) & (y < hi * h), region_of, 3)
        self._conf_region_of = conf_of
        self._n_conf_samples = np.bincount(conf_of, minlength=4)[:3]
        self._column_edges = np.rint(edges).astype(np.intp)
        self._points, self._size_hw = points_xy_px, size_hw

    def in_region(self, field: FlowField, region: int) -> np.ndarray:
        """(N,) bool: which samples of ``field`` fall in region 0 (left), 1 or 2."""
        if field.points_xy_px is not self._points or field.image_size_hw != self._size_hw:
            self._assign(field.points_xy_px, field.image_size_hw)
        return self._region_of == region

    def __call__(
        self, field: FlowField, texture_profile: np.ndarray, *, derotated: bool
    ) -> RegionFlow:
        """Per-region statistics of ``field``; ``texture_profile`` (W,) as made by
        :func:`vision.preprocess.texture_profile` over ``confidence_rows``.

        Confidence is read from the lower half of the image by default: below the horizon
        (the camera looks level), where a surface near beside the vehicle must show (the
        ground behind it is farther) and where the sky, plain as it is, never does; so open
        ground is not read as blind, while a plain wall or a dark room still is."""
        if field.points_xy_px is not self._points or field.image_size_hw != self._size_hw:
            self._assign(field.points_xy_px, field.image_size_hw)
        cfg = self.config
        k = cfg.trim_count
        flow = field.flow_px_s
        mags = np.sqrt(np.einsum("ij,ij->i", flow, flow))
        region = np.where(field.valid, self._region_of, 3)
        magnitudes, n_valid = trimmed_means(mags, region, 3, k, nonnegative=True)
        fx_sum = np.bincount(region, weights=flow[:, 0], minlength=4)
        tracked = np.bincount(np.where(field.valid, self._conf_region_of, 3), minlength=4)[
            :3
        ] / np.maximum(self._n_conf_samples, 1)
        h = field.image_size_hw[0]
        band_rows = max(1, int(cfg.confidence_rows[1] * h) - int(cfg.confidence_rows[0] * h))
        e = self._column_edges
        tex_sum = np.add.reduceat(texture_profile, e[:3]) if e[-1] > e[2] else np.zeros(3)
        stats = []
        for r in range(3):
            n = int(n_valid[r])
            magnitude = float(magnitudes[r])
            cols = max(1, int(e[r + 1] - e[r]))
            texture = float(tex_sum[r]) / (band_rows * cols)
            stats.append(
                _stats(
                    magnitude,
                    float(fx_sum[r]),
                    n,
                    int(self._n_samples[r]),
                    float(tracked[r]),
                    texture,
                    cfg,
                )
            )
        return RegionFlow(
            left=stats[0],
            middle=stats[1],
            right=stats[2],
            timestamp_s=field.timestamp_s,
            dt_s=field.dt_s,
            derotated=derotated,
        )


def region_flow(
    field: FlowField, texture_profile: np.ndarray, cfg: RegionsConfig, *, derotated: bool
) -> RegionFlow:
    """Per-region statistics of ``field`` (uncached form of :class:`RegionSplitter`)."""
    return RegionSplitter(cfg)(field, texture_profile, derotated=derotated)
