"""The frontal stage's depth profile: per lateral offset ahead of the vehicle, the nearest
surface on which enough remembered points agree, and the questions the stage asks of it (the
nearest surface in a swept band, the nearest clear way, whether a side is closed)."""

from __future__ import annotations

import math

import numpy as np

from beesight.control.config import FrontalConfig

BIN_M = 0.15  # lateral resolution of the depth profile
SPAN_M = 3.9  # the profile covers +-SPAN_M (a multiple of BIN_M: bin edges at 0 and +-k BIN_M, so
# a band [-w, w] is symmetric; 4.0 put them at -0.4 and +0.5 around the swept +-0.45)
CONFIRM_POINTS = 6  # points of a bin that must agree on a depth for a surface to be there
CONFIRM_SPREAD = 0.2  # ... within this fraction of it
SIDE_SAFE_M = 0.9  # a surface this near beside the swept band closes that side (moving on)
SIDE_HELD_M = 0.65  # ... held (no forward motion), sidestepping slowly: only what a sideways
# move would touch closes it (the disc, radius 0.25 m, sweeps forward offsets within
# path_half_width_m of its centre; 0.2 m is left for depth error and drift); between the two, a
# held vehicle sidesteps at the re-measure speed. A wall spanning ahead at the stop distance
# (1.0 m) must not close the sides (sliding along it is how the way on is found), while a wall
# beside, which the camera sees only from where it enters the view, is seen from farther than
# a slow sidestep needs to stop
NOISE_K = 2.0  # a surface counts when its inverse depth is this many sigma from "far"
PITCH_MARGIN = 0.09  # tan 5 deg: the horizon moves this much with the vehicle's tilt
GROUND_FACTOR = 1.1
CREDIBLE = 0.25  # a point counts ahead where its depth's sigma is at most this much of the
# distance left to it: a far, noisy measurement carried close by the vehicle's motion is not
# a near surface (the minimum over many such points is biased near); a near one measures again.
# At 0.35, a brick wall's upper courses (their half-brick period aliases the tracker to ~2x
# the flow), measured to ~20% at 1.5-2 m and carried to 1 m, held a vehicle in a 1.6 m
# corridor 4 times in 30 seeds; at 0.25 none, and every thin trunk is still seen in time


class DepthProfile:
    """Nearest surface ahead per lateral offset (bins of ``BIN_M`` over +-``SPAN_M``)."""

    def __init__(self, nearest_m: np.ndarray) -> None:
        self.nearest_m = nearest_m
        self.offsets_m = (np.arange(nearest_m.size) + 0.5) * BIN_M - SPAN_M

    @classmethod
    def of(cls, right_m: np.ndarray, forward_m: np.ndarray) -> DepthProfile:
        """Per bin, the nearest depth at which ``CONFIRM_POINTS`` points agree (within
        ``CONFIRM_SPREAD`` of it): a surface seen over frames piles up, a mis-track does not."""
        n_bins = int(round(2 * SPAN_M / BIN_M))
        nearest = np.full(n_bins, np.inf)
        b = np.floor((right_m + SPAN_M) / BIN_M).astype(np.intp)
        keep = (b >= 0) & (b < n_bins) & (forward_m > -0.5)
        if int(keep.sum()) >= CONFIRM_POINTS:
            b, z = b[keep], np.maximum(forward_m[keep].astype(np.float64), 0.0)
            key = np.sort(b * 1000.0 + z)  # by bin, then depth (depths are under 1000 m)
            bins, z = (key // 1000.0).astype(np.intp), key % 1000.0
            # the points from each one to CONFIRM_SPREAD (and 0.1 m) deeper, within its bin
            upto = np.searchsorted(key, key + z * CONFIRM_SPREAD + 0.1, "right")
            confirmed = (upto - np.arange(key.size) >= CONFIRM_POINTS) & (bins[upto - 1] == bins)
            np.minimum.at(nearest, bins[confirmed], z[confirmed])
        return cls(nearest)

    def band(self, lo_m: float, hi_m: float) -> float:
        """Nearest surface over lateral offsets [lo, hi]."""
        sel = (self.offsets_m >= lo_m) & (self.offsets_m <= hi_m)  # bins centred inside
        return float(self.nearest_m[sel].min()) if sel.any() else math.inf

    def path(self, shift_m: float, half_width_m: float) -> float:
        """Nearest surface in the band swept at ``shift_m``."""
        return self.band(shift_m - half_width_m, shift_m + half_width_m)

    def gap(
        self,
        cfg: FrontalConfig,
        prefer: int,
        beside: DepthProfile,
        closed: frozenset[int] = frozenset(),
        way_m: float = SIDE_SAFE_M,
    ) -> float | None:
        """The smallest lateral shift whose swept band is clear beyond the evade distance and
        whose way there passes nothing nearer than ``way_m`` (``SIDE_SAFE_M`` moving on,
        ``SIDE_HELD_M`` held: a sideways move passes along what it is held short of); ties go
        to ``prefer`` (+1 right, -1 left); never toward a side in ``closed`` (one the camera
        cannot see). None: no such shift within ``max_shift_m``."""
        hw = cfg.path_half_width_m
        steps = int(round(cfg.max_shift_m / BIN_M))
        for i in range(steps + 1):
            for sign in (prefer, -prefer) if i else (1,):
                if i and sign in closed:
                    continue
                s = sign * i * BIN_M
                if self.path(s, hw) <= cfg.evade_distance_m:
                    continue
                lo, hi = (min(0.0, s) - hw, max(0.0, s) + hw)
                if beside.band(lo, hi) > way_m:
                    return s
        return None

    def away_from_nearest(self, half_width_m: float) -> int:
        """-1 (left) or +1 (right): away from the side where the nearest surface within
        +-``half_width_m`` lies (a surface's lateral side survives a misread depth); 0: none."""
        sel = np.abs(self.offsets_m) <= half_width_m
        near = self.nearest_m[sel]
        if not np.isfinite(near).any():
            return 0
        close = near <= near.min() + 0.5
        centre = float(self.offsets_m[sel][close].mean())
        return -1 if centre > 0 else 1

    def side_closed(
        self, direction: int, half_width_m: float, within_m: float = SIDE_SAFE_M
    ) -> bool:
        """Something nearer than ``within_m`` just beyond the swept band on that side
        (``SIDE_HELD_M`` for a vehicle that is not moving forward)."""
        if direction > 0:
            return self.band(half_width_m, half_width_m + 0.4) < within_m
        return self.band(-half_width_m - 0.4, -half_width_m) < within_m


def surface_points(
    ahead, height_m: float | None, cfg: FrontalConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X right, Z forward, sigma of Z) of the samples that are surely in the way: measured
    significantly (inverse depth ``NOISE_K`` sigma above zero), within the height band,
    and, below the horizon, surely nearer than the ground along their ray (the ground at
    ``height_m``, the horizon allowed ``PITCH_MARGIN`` for the vehicle's tilt): the
    ground's far, poorly measured samples would otherwise read as something ahead."""
    rho, x, y = ahead.rho_per_m, ahead.x, ahead.y
    sure = rho - np.float32(NOISE_K) * ahead.sigma_per_m
    z = np.float32(1.0) / rho
    down = y * z
    sel = (sure > 0.0) & (down > -cfg.band_above_m) & (down < cfg.band_below_m)
    sel &= z < cfg.lookahead_m
    if height_m is not None and math.isfinite(height_m) and height_m > 0.05:
        ground = np.maximum(y + np.float32(PITCH_MARGIN), 0.0) / np.float32(height_m)
        sel &= sure > np.float32(GROUND_FACTOR) * ground
        sel &= down < np.float32(height_m - cfg.ground_margin_m)
    z = z[sel]
    return (x[sel] * z), z, ahead.sigma_per_m[sel] * z * z  # sigma of 1/rho: sigma_rho / rho^2
