"""What is ahead, in metres: surface points from the translational flow (beesight's frontal
stage; the paper's models read only the L/M/R flow magnitudes).

With the rotation removed (derotation), the flow of a point at depth Z seen at normalised
image position (x, y) is (1/Z) * a, with a = (fx (x Tz - Tx), fy (y Tz - Ty)) for the camera's
translation T = (Tx right, Ty down, Tz forward): Longuet-Higgins & Prazdny's translational
field. Each tracked sample whose ``a`` is large enough to measure (away from the focus of
expansion) gives its inverse depth by least squares, rho = (f . a) / |a|^2, and so a point
(X, Y, Z) = (x, y, 1) / rho in the camera frame. Forward motion measures what is ahead
(looming) except near the image centre; a sidestep measures it by parallax, everywhere,
which is how a vehicle held short of something re-measures it.

Separately, the expansion of the middle of the view times contact with whatever moves: an
obstacle coming head-on at a hovering vehicle expands although the vehicle's own translation
is zero. It is fitted per tile over many samples (``_looming_s``), not per sample: one
sample's expansion rate, (f . d) / |d|^2 with d its offset from the principal point, is
tracking noise over a short lever arm near the centre, and hovering read 1-7 s to contact
from nothing; a sidestep's parallax, or a door sliding across, shifts the flow of a tile
without expanding it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from beesight.vision.translation import CameraVelocity
from beesight.vision.types import CameraIntrinsics, FlowField


@dataclass(frozen=True, eq=False)
class AheadPoints:
    """Samples whose depth one frame measured: normalised image position (``x`` right, ``y``
    down), inverse depth ``rho_per_m`` and its one-sigma noise ``sigma_per_m`` (from the flow
    noise over the sample's translational sensitivity |a|). ``velocity``: the camera's
    translation they were measured with. ``looming_s``: time to contact of what expands
    fastest in the central third of the image (inf when nothing does)."""

    x: np.ndarray
    y: np.ndarray
    rho_per_m: np.ndarray
    sigma_per_m: np.ndarray
    velocity: CameraVelocity
    timestamp_s: float
    looming_s: float = math.inf
    moving_ahead: int = 0  # samples in the image centre moving as no static surface does
    moving_left: int = 0  # ... and anywhere left and right of the centre line
    moving_right: int = 0
    # ... of those outside the centre, how many move toward it (into the path: a mover that
    # will cross it; moving outward, the static model reads the flow as a near surface)
    moving_inward: int = 0
    # where moving samples are, for the map's lane: their tan angles (at most MOVER_SAMPLES)
    # and, per sample, the lowest part of the group it moves alike with (normalised y, +
    # down): over the ground at height h, a mover seen at y is at most h / y deep (each
    # moving thing at its own depth: a door near and a cart far in one frame)
    moving_tan: np.ndarray = dataclasses.field(default_factory=lambda: np.empty(0, np.float32))
    moving_low_y: np.ndarray = dataclasses.field(default_factory=lambda: np.empty(0, np.float32))
    # ... and their flow across, tan/s (the vehicle's own translation not removed: its depth
    # is unknown here; the map removes it at the mover's deepest place)
    moving_tan_rate_s: np.ndarray = dataclasses.field(
        default_factory=lambda: np.empty(0, np.float32)
    )

    @property
    def count(self) -> int:
        return int(self.rho_per_m.shape[0])

    @property
    def forward_m(self) -> np.ndarray:
        return np.float32(1.0) / self.rho_per_m

    @property
    def right_m(self) -> np.ndarray:
        return self.x / self.rho_per_m

    @property
    def down_m(self) -> np.ndarray:
        return self.y / self.rho_per_m


MIN_TRANSLATION_PX_S = 30.0
"""|a| below which a sample's depth is not measured: at 1 m/s a sample must lie ~0.2 fx from
the focus of expansion."""
FLOW_NOISE_PX = 0.3
"""One-sigma tracking noise of a flow sample, pixels per frame (LK on the paper's 320x200)."""
MAX_RANGE_M = 12.0
MAX_RESIDUAL = 0.35
"""The part of a sample's flow across the translational direction it may have, relative to
its translational flow (plus twice the tracking noise)."""
MOVING_MIN_PX_S = 25.0  # a moving sample's flow: 2.5 px a frame at 10 fps
LOOMING_TILES = 3  # tile centres spread evenly over +-LOOMING_SPAN of the width, each tile
LOOMING_SPAN = 0.25  # (the middle half of the view) ...
LOOMING_TILE = 0.25  # ... this fraction of the width wide (overlapping by half)
LOOMING_TOP = 0.4  # of fy over the horizon: higher, a ceiling or the sky, not what comes
LOOMING_MIN_SAMPLES = 8  # a tile with fewer flowing samples is not timed
LOOMING_FLOW_SIGMAS = 2.0  # a sample flows when its flow exceeds this many noise sigmas
MOVER_SAMPLES = 48
MOVER_NEIGHBOUR = 1.6  # a moving sample's neighbours lie within this many sample spacings ...
MOVER_AGREE = 0.35  # ... and move alike: flows differing by less than this fraction


def surface_points(
    field: FlowField, intrinsics: CameraIntrinsics, velocity: CameraVelocity
) -> AheadPoints:
    """The samples of ``field`` (derotated, not yet made forward-only) whose depth the
    camera's translation ``velocity`` measures, nearer than ``MAX_RANGE_M``; with the counts of
    samples moving as no static surface does and the looming time of the centre. The sample
    geometry, inverse depths and residuals are computed once, for all three."""
    k = intrinsics
    p = field.points_xy_px
    fx, fy = np.float32(k.fx_px), np.float32(k.fy_px)
    dx = p[:, 0] - np.float32(k.cx_px)  # offsets from the principal point, px
    dy = p[:, 1] - np.float32(k.cy_px)
    x, y = dx / fx, dy / fy
    tz = np.float32(velocity.forward_m_s)
    tx, ty = np.float32(velocity.right_m_s), np.float32(velocity.down_m_s)
    au = fx * (x * tz - tx)
    av = fy * (y * tz - ty)
    n2 = au * au + av * av
    fu, fv = field.flow_px_s[:, 0], field.flow_px_s[:, 1]
    mag2 = fu * fu + fv * fv  # (the movers' and the looming's test of how much flows)
    # least-squares inverse depth of every sample (>= 0), and what of its flow is left over
    rho = np.maximum((fu * au + fv * av) / np.maximum(n2, np.float32(1e-6)), 0.0)
    ru, rv = fu - rho * au, fv - rho * av
    res2 = ru * ru + rv * rv
    noise = np.float32(FLOW_NOISE_PX / field.dt_s)
    # measurable (away from the focus of expansion), near enough, and what a static surface
    # shows: along a, the residual within the noise (a mis-track, noise in the sky, a moving
    # object's own motion point elsewhere)
    measurable = n2 > np.float32(MIN_TRANSLATION_PX_S**2)
    ok = field.valid & measurable
    ok &= rho > np.float32(1.0 / MAX_RANGE_M)
    ok &= res2 < (np.float32(MAX_RESIDUAL) * rho) ** 2 * n2 + np.float32(4.0) * noise * noise
    centre = np.abs(dx) < np.float32(k.width_px / 6.0)  # the middle third
    r2 = dx * dx + dy * dy
    h, w = field.image_size_hw
    # a moving sample's neighbours lie this near (px): MOVER_NEIGHBOUR mean sample spacings
    near_px = MOVER_NEIGHBOUR * math.sqrt(h * w / max(p.shape[0], 1))
    gap_tan = near_px / k.fx_px
    counts, mover_tan, mover_low_y, mover_rate, outward = _moving(
        field, x, y, dx, dy, r2, res2, mag2, centre, ru, rv, near_px, gap_tan
    )
    moving_centre, moving_left, moving_right, moving_inward = counts
    if outward.any():
        # beside what shows itself moving away from the centre, what looks static is the
        # same thing whose motion runs along the expansion: a door sliding back reads as a
        # near surface (moving toward the centre, it reads farther: those points stay, a
        # person walking into the path is still a surface)
        ok &= ~_beside(x, mover_tan[outward], np.float32(gap_tan))
    return AheadPoints(
        moving_tan=mover_tan,
        moving_low_y=mover_low_y,
        moving_tan_rate_s=mover_rate / fx,
        moving_ahead=moving_centre,
        moving_left=moving_left,
        moving_right=moving_right,
        moving_inward=moving_inward,
        x=x[ok],
        y=y[ok],
        rho_per_m=rho[ok],
        sigma_per_m=noise / np.sqrt(n2[ok]),
        velocity=velocity,
        timestamp_s=field.timestamp_s,
        looming_s=_looming_s(field, dx, dy, mag2, k),
    )


def _moving(field, x, y, dx, dy, r2, res2, mag2, centre, ru, rv, near_px, gap_tan):
    """Samples whose flow is large, not what any static surface shows, and not expanding (what
    the vehicle's translation does not explain of it):
    something moving across the way (a sliding door, a crossing obstacle), whose depth the
    static model cannot give. (What expands is coming closer: the looming cue's.) Within the
    height band, the counts in the image's middle third, over the whole width left and
    right of its centre line, and outside the middle third moving toward it (the residual
    ``ru``, what the vehicle's own translation does not explain, pointing at the centre line:
    it will cross the path); at any height below the top of the band, of those that move
    alike with their neighbours (``_coherent``), their directions (tan), the 90th percentile of
    their y (the mover's lowest part, near its ground contact) and their flow across (px/s)."""
    fu = field.flow_px_s[:, 0]
    # what the vehicle's own translation does not explain, expanding away from the image
    # centre, is something approaching: looming, not crossing (the raw flow expands wherever
    # the vehicle flies forward: a person walking into the path at speed expanded, and was
    # no mover at all)
    expanding = ru * dx + rv * dy > np.float32(0.7) * np.sqrt(res2 * r2)
    anywhere = (
        field.valid
        & (y > -0.6)
        & ~expanding
        & (mag2 > np.float32(MOVING_MIN_PX_S**2))
        & (res2 > np.float32(0.25) * mag2)
    )
    # every candidate is counted (a person a few metres off covers one column: one sample a
    # frame, added up over frames), but placed for the map's lane only where it moves alike
    # with its neighbours (the sky's scatter put lanes right ahead)
    moving = anywhere & (y < 0.35)
    anywhere = _coherent(field, anywhere, mag2, near_px)
    counts = (
        int((moving & centre).sum()),
        int((moving & (x < 0.0)).sum()),
        int((moving & (x > 0.0)).sum()),
        int((moving & ~centre & (ru * dx < 0.0)).sum()),
    )
    n = int(anywhere.sum())  # 0, or groups of three or more
    if not n:
        empty = np.empty(0, np.float32)
        return counts, empty, empty, empty, np.empty(0, bool)
    xs, ys, us = x[anywhere], y[anywhere], fu[anywhere]
    low_y = _low_y_per_thing(xs, ys, gap_tan)
    every = max(1, n // MOVER_SAMPLES)
    outward = (ru * dx)[anywhere] > 0.0  # what it moves of its own points away from the centre
    return counts, xs[::every], low_y[::every], us[::every], outward[::every]


def _beside(x: np.ndarray, tan: np.ndarray, gap_tan: np.float32) -> np.ndarray:
    """Which of ``x`` lie within ``gap_tan`` of any of ``tan`` (sorted once, then a binary
    search per sample: a dense flow's thousand samples stay cheap)."""
    near = np.concatenate(([-np.inf], np.sort(tan), [np.inf])).astype(np.float32)
    i = np.searchsorted(near, x)
    return np.minimum(x - near[i - 1], near[i] - x) <= gap_tan


def _coherent(
    field: FlowField, candidate: np.ndarray, mag2: np.ndarray, near_px: float
) -> np.ndarray:
    """The candidates in a group of three or more that move alike, each within ``near_px``
    (``MOVER_NEIGHBOUR`` sample spacings) of the next (a sample with two such neighbours, and
    its neighbours): a moving object covers neighbouring samples with one motion; the flow
    of a textureless surface (a sky, a white wall: equalised sensor noise) scatters every
    way from sample to sample, and passes the tracker's checks now and then. The spacing is
    the samples' mean over the image area; the neighbours come from a k-d tree (a dense
    flow's thousand candidates stay cheap)."""
    idx = np.flatnonzero(candidate)
    out = np.zeros_like(candidate)
    if idx.size < 3:
        return out
    pairs = cKDTree(field.points_xy_px[idx]).query_pairs(near_px, output_type="ndarray")
    if not pairs.size:
        return out
    a, b = pairs[:, 0], pairs[:, 1]
    f, m2 = field.flow_px_s[idx], mag2[idx]
    d = f[a] - f[b]
    alike = (d * d).sum(axis=1) < np.float32(MOVER_AGREE**2) * np.maximum(m2[a], m2[b])
    a, b = a[alike], b[alike]
    hub = np.bincount(a, minlength=idx.size) + np.bincount(b, minlength=idx.size) >= 2
    keep = hub.copy()
    keep[a[hub[b]]] = True
    keep[b[hub[a]]] = True
    out[idx[keep]] = True
    return out


def _low_y_per_thing(x: np.ndarray, y: np.ndarray, gap: float) -> np.ndarray:
    """Per sample, the 90th percentile of y over the columns it is one thing
    with: runs of samples, in order across the image, no more than ``gap`` apart (a door
    on the left and something far right of the centre are two; one thing's parts above
    and below the horizon are one, placed by its lower part)."""
    order = np.argsort(x, kind="stable")
    thing = np.concatenate(([0], np.cumsum(np.diff(x[order]) > gap)))
    by = np.lexsort((y[order], thing))  # by thing, then y
    first = np.searchsorted(thing[by], thing[by], side="left")
    count = np.bincount(thing)[thing[by]]
    pos = 0.9 * (count - 1)  # np.percentile's linear interpolation, per thing
    lo = np.floor(pos).astype(np.intp)
    sorted_y = y[order[by]]
    below, above = sorted_y[first + lo], sorted_y[first + np.ceil(pos).astype(np.intp)]
    low = np.empty_like(y)
    low[order[by]] = below + (pos - lo) * (above - below)
    return low


def _looming_s(field: FlowField, dx, dy, mag2, k: CameraIntrinsics) -> float:
    """Time to contact of what expands in the middle of the view: per tile (``LOOMING_TILES``
    across the middle half, ``LOOMING_TILE`` of the width each, the rows below
    ``LOOMING_TOP`` of fy over the horizon), the least-squares expansion rate of the flow
    about the tile's own mean, horizontally and vertically (s^-1); a tile's rate is the
    smaller of the two, and the time is the inverse of the largest tile's. An object coming
    expands both ways at 1 / its time to contact, wherever the focus of expansion lies; what
    slides across (a door, a sidestep's parallax) only shifts a tile, and its edge steps the
    flow one way only (horizontally): neither reads as expansion. Fitted over a tile's
    samples instead of per sample, the tracking noise averages out: hovering, a static scene
    reads tens of seconds, not the 1-7 s of the second-largest per-sample rate. Only the
    samples that flow (``LOOMING_FLOW_SIGMAS`` of the tracking noise) are fitted: hovering,
    the static scene around a crate coming at the vehicle flows by the noise only, and fitted
    with it the crate read twice its time to contact (5-8 s at 2-3 s)."""
    flowing = np.float32(LOOMING_FLOW_SIGMAS * FLOW_NOISE_PX / field.dt_s) ** 2
    ok = field.valid & (dy > np.float32(-LOOMING_TOP * k.fy_px)) & (mag2 > flowing)
    x, y = dx[ok], dy[ok]
    fu, fv = field.flow_px_s[ok, 0], field.flow_px_s[ok, 1]
    span = LOOMING_SPAN * k.width_px
    centres = np.linspace(-span, span, LOOMING_TILES, dtype=np.float32)
    tile = np.abs(x[None, :] - centres[:, None]) < np.float32(LOOMING_TILE * k.width_px / 2)
    # the sums every tile's two least-squares fits need, in one product (tiles x 8)
    sums = tile.astype(np.float32) @ np.stack([x, y, fu, fv, x * x, y * y, x * fu, y * fv], 1)
    count = tile.sum(axis=1)
    n = np.maximum(count, 1).astype(np.float32)
    mx, my, mu, mv = (sums[:, i] / n for i in range(4))
    sxx, syy = sums[:, 4] - n * mx * mx, sums[:, 5] - n * my * my
    fit = (count >= LOOMING_MIN_SAMPLES) & (sxx > 1.0) & (syy > 1.0)
    if not fit.any():
        return math.inf
    across = (sums[fit, 6] - n[fit] * mx[fit] * mu[fit]) / sxx[fit]
    down = (sums[fit, 7] - n[fit] * my[fit] * mv[fit]) / syy[fit]
    best = float(np.minimum(across, down).max())
    return 1.0 / best if best > 1e-3 else math.inf
