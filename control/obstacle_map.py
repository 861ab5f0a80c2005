"""The local obstacle map: a 2-D grid in the odometry frame around the vehicle (0.1 m cells,
+-10.4 m, scrolling with it) that every move consults (control.frontal).

Three layers per cell: hit ``evidence`` (surface points add, the camera's free rays erode;
occupied at ``OCCUPIED``, never forgotten by time), ``seen`` (a camera ray or the vehicle's
own footprint covered it), and ``lane_until_s`` (something that moved passed through it: closed
until then); and two that shape a lane: ``swept_until_s`` (a mover was seen there) and
``back_until_s`` (one was seen there moving away from the path: it goes back and forth).
A move is checked for the disc the vehicle sweeps over its stopping distance: how far it
goes to an occupied cell, to one or a live lane, and to one or a cell never seen beyond an
allowance (control.map_check turns these into speeds; PX4's collision prevention with
``CP_GO_NO_DATA = 0`` moves nowhere it has no data: PX4-Autopilot
src/lib/collision_prevention/CollisionPrevention.cpp).
Pure and I/O-free; the per-frame work touches only the cells a frame sees."""

from __future__ import annotations

import math

import numpy as np

from beesight.control.map_stencils import (
    CELL_M,
    HALF_CELLS,
    MAX_CHECK_M,
    Stencils,
    disc_cells,
    flat_offsets,
)
from beesight.control.types import Pose

SCROLL_M = 3.0  # the origin follows the vehicle in whole cells once it is this far off
HIT = 1.0  # evidence a frame's credible surface points add to their cells
FREE = 0.5  # ... a free ray passing through takes off (a mis-track is erased when seen through)
EVIDENCE_MIN, EVIDENCE_MAX = -2.0, 8.0
OCCUPIED = 2.5  # evidence from this on: a surface
HIT_SIGMA_M = 0.2  # points whose depth sigma is larger do not mark cells (a cell is 0.1 m)
FREE_RANGE_M = 5.0  # free rays reach at most this far
FREE_SHORT_M = 0.2  # ... and stop this far short of the surface they meet
RAY_BINS = 64  # free rays across the view, in tan(angle); depth is binned 4 to one
DEPTH_BINS = 16
VIEW_TAN = 0.95  # the rays' extent: just inside the 90-degree view
LANE_DEPTH_M = 1.2  # a mover's lane, nearer than the deepest place it can be (ground contact)
LANE_BEYOND_M = 0.3  # ... and this far beyond
LANE_RADIUS_M = 0.4  # each seen place of the mover widened by this
MAX_REACH_TAN = 1.0  # a mover's reach across in one lane, at most (a mis-tracked speed)
SWEPT_KEEP_S = 20.0  # where a mover was seen, and where one moved away from the path, kept
SWEPT_RADIUS_M = 0.2  # ... each seen place widened by this
_POINT = np.zeros(1, np.intp)  # a disc of one cell (flat offsets)
_DISC_CELLS = math.ceil(max(LANE_RADIUS_M, SWEPT_RADIUS_M) / CELL_M)  # the widest one's radius
_REACH_STEPS = np.linspace(0.0, 1.0, 21)  # its lane is marked at these fractions of the reach
YAW_STEP_RAD = math.radians(0.5)  # the stencils are turned anew when the heading moves this
# every stencil stays within the grid: the vehicle is within SCROLL_M of its centre
assert SCROLL_M + max(FREE_RANGE_M, MAX_CHECK_M + 0.5) + 0.2 < HALF_CELLS * CELL_M


def _per_bin(tan: np.ndarray, depth: np.ndarray, last: bool, empty: float) -> np.ndarray:
    """Per depth bin (by direction, tan right): the largest (``last``) or smallest depth in
    it, ``empty`` where none."""
    b = ((tan + np.float32(VIEW_TAN)) * np.float32(DEPTH_BINS / (2 * VIEW_TAN))).astype(np.intp)
    np.minimum(np.maximum(b, 0, out=b), DEPTH_BINS - 1, out=b)  # (np.clip's overhead is 10 us)
    out = np.full(DEPTH_BINS, empty, np.float32)
    (np.maximum if last else np.minimum).at(out, b, depth)
    return out


class ObstacleMap:
    """See the module docstring. ``update`` each frame, then ask ``clearance_m``."""

    def __init__(self, radius_m: float, unseen_allowance_m: float, lane_keep_s: float) -> None:
        self.radius_m = radius_m
        self.unseen_allowance_m = unseen_allowance_m
        self.lane_keep_s = lane_keep_s
        n = 2 * HALF_CELLS
        self.evidence = np.zeros((n, n), np.float32)
        self.seen = np.zeros((n, n), bool)
        self.lane_until_s = np.full((n, n), -np.inf, np.float32)
        self.swept_until_s = np.full((n, n), -np.inf, np.float32)
        self.back_until_s = np.full((n, n), -np.inf, np.float32)
        # flat views of the layers (a scroll moves their contents in place)
        self._evidence, self._seen = self.evidence.reshape(-1), self.seen.reshape(-1)
        self._lane_until_s = self.lane_until_s.reshape(-1)
        self._swept_until_s = self.swept_until_s.reshape(-1)
        self._back_until_s = self.back_until_s.reshape(-1)
        self.origin_ne_m = (0.0, 0.0)  # the grid's centre
        self._started = False
        self.measured = False  # a frame has measured depth
        self.now_s = 0.0
        self._disc = disc_cells(radius_m)
        self._own = disc_cells(max(radius_m - CELL_M, CELL_M))
        # a mover's discs as flat offsets (north and east: a disc, near enough turned any way)
        self._lane_disc = flat_offsets(disc_cells(LANE_RADIUS_M)[::2])
        self._swept_disc = flat_offsets(disc_cells(SWEPT_RADIUS_M))
        tan = np.linspace(-VIEW_TAN, VIEW_TAN, RAY_BINS)
        ranges = np.arange(0.3, FREE_RANGE_M + 1e-6, CELL_M)
        norm = np.sqrt(1.0 + tan * tan)
        # per ray sample: (right, forward) in the body frame, its range and its depth bin
        self._ray_r = np.outer(tan / norm, ranges).ravel()
        self._ray_f = np.outer(1.0 / norm, ranges).ravel().astype(np.float32)
        self._stencils: Stencils | None = None
        self._ray_bin = np.repeat(np.arange(RAY_BINS) * DEPTH_BINS // RAY_BINS, ranges.size)

    # ------------------------------------------------------------------ the cells
    def _stencil(self, yaw_rad: float) -> Stencils:
        st = self._stencils
        if st is None or abs(math.remainder(yaw_rad - st.yaw_rad, 2 * math.pi)) > YAW_STEP_RAD:
            st = Stencils(
                yaw_rad, self._own, self._ray_r, self._ray_f, self._disc, self.unseen_allowance_m
            )
            self._stencils = st
        return st

    def _base(self, pose: Pose) -> int:
        """The flat index of the vehicle's cell."""
        i = int(round((pose.north_m - self.origin_ne_m[0]) / CELL_M - 0.5)) + HALF_CELLS
        j = int(round((pose.east_m - self.origin_ne_m[1]) / CELL_M - 0.5)) + HALF_CELLS
        return i * (2 * HALF_CELLS) + j

    def _point_cells(
        self, pose: Pose, right_m: np.ndarray, forward_m: np.ndarray, clip: int = -1
    ) -> np.ndarray:
        """Flat cells of body-frame points: within the grid when nearer than the free range,
        else ``clip`` them to this many cells inside its edge (never queried)."""
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        i0 = (pose.north_m - self.origin_ne_m[0]) / CELL_M + HALF_CELLS
        j0 = (pose.east_m - self.origin_ne_m[1]) / CELL_M + HALF_CELLS
        k = 1.0 / CELL_M
        i = np.floor(i0 + (forward_m * (c * k) - right_m * (s * k))).astype(np.intp)
        j = np.floor(j0 + (forward_m * (s * k) + right_m * (c * k))).astype(np.intp)
        if clip >= 0:
            lo, hi = clip, 2 * HALF_CELLS - 1 - clip
            i, j = np.minimum(np.maximum(i, lo), hi), np.minimum(np.maximum(j, lo), hi)
        return i * (2 * HALF_CELLS) + j

    def _scroll(self, pose: Pose) -> None:
        """Keep the vehicle near the grid's centre, moving the layers by whole cells."""
        if not self._started:
            self.origin_ne_m, self._started = (pose.north_m, pose.east_m), True
            return
        dn = round((pose.north_m - self.origin_ne_m[0]) / CELL_M)
        de = round((pose.east_m - self.origin_ne_m[1]) / CELL_M)
        if max(abs(dn), abs(de)) * CELL_M < SCROLL_M:
            return
        for layer, empty in (
            (self.evidence, 0.0),
            (self.seen, False),
            (self.lane_until_s, -np.inf),
            (self.swept_until_s, -np.inf),
            (self.back_until_s, -np.inf),
        ):
            moved = np.full_like(layer, empty)
            n = layer.shape[0]
            src_i = slice(max(dn, 0), n + min(dn, 0))
            dst_i = slice(max(-dn, 0), n + min(-dn, 0))
            src_j = slice(max(de, 0), n + min(de, 0))
            dst_j = slice(max(-de, 0), n + min(-de, 0))
            moved[dst_i, dst_j] = layer[src_i, src_j]
            layer[...] = moved
        self.origin_ne_m = (self.origin_ne_m[0] + dn * CELL_M, self.origin_ne_m[1] + de * CELL_M)

    # ------------------------------------------------------------------ each frame
    def update(
        self,
        pose: Pose,
        now_s: float,
        surface: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        measured: tuple[np.ndarray, np.ndarray] | None,
        movers=(),
    ) -> None:
        """One frame. ``surface``: the credible points in the height band (right, forward, sigma
        of forward, metres, body frame). ``measured``: every sample whose depth the frame
        measured, at any height ((tan right, forward m)): a free ray reaches at most as far as
        its direction was measured, and short of the surface it meets. ``movers``: per thing
        moving as no static surface does, the tan angles of its samples, how far across each
        goes while its lane is kept (tan), the deepest place it can be, and which samples move
        away from the path (none: nothing moved, or its place is unknown)."""
        self._scroll(pose)
        self.now_s = now_s
        own = self._base(pose) + self._stencil(pose.yaw_rad).own
        self._seen[own] = True  # where the vehicle is, is free
        self._evidence[own] = np.minimum(self._evidence[own], 0.0)
        if measured is not None and measured[0].size:
            self.measured = True
            self._free_rays(pose, surface, measured)
        if surface is not None and surface[0].size:
            x, z, sz = surface
            sure = (sz <= HIT_SIGMA_M) & (z <= FREE_RANGE_M)
            if sure.any():
                cells = self._point_cells(pose, x[sure], z[sure])
                # one frame is one observation of a cell, however many of its points fall in it
                self._evidence[cells] = np.minimum(self._evidence[cells] + HIT, EVIDENCE_MAX)
                self._seen[cells] = True
        for mover in movers:
            self._lane(pose, now_s, *mover)

    def _free_rays(self, pose: Pose, surface, measured) -> None:
        tan, depth = measured
        # per depth bin: as far as a sample measured (at any height), short of a surface
        reach = np.minimum(_per_bin(tan, depth, last=True, empty=0.0), FREE_RANGE_M)
        if surface is not None and surface[0].size:
            x, z, _ = surface
            reach = np.minimum(reach, _per_bin(x / z, z, last=False, empty=np.inf) - FREE_SHORT_M)
        cells = (
            self._base(pose) + self._stencil(pose.yaw_rad).rays[self._ray_f < reach[self._ray_bin]]
        )
        self._seen[cells] = True
        self._evidence[cells] = np.maximum(self._evidence[cells] - FREE, EVIDENCE_MIN)

    def _lane(
        self,
        pose: Pose,
        now_s: float,
        tan: np.ndarray,
        reach: np.ndarray,
        deepest_m: float,
        outward: np.ndarray,
    ) -> None:
        """The places a mover can be in until its lane is released: from each seen direction
        on along its own motion across (``reach``, tan: as far as it goes in ``lane_keep_s`` at
        the speed it is seen moving, a constant-velocity reachable set), over the depths from
        its ground contact less ``LANE_DEPTH_M``, widened; closed for ``lane_keep_s``.

        A mover seen mostly where one was seen moving away from the path (``outward``: a door
        sliding back, a person pacing) within ``SWEPT_KEEP_S`` goes back and forth: its lane
        is only where movers were seen in that time (a door that turns short of the path
        every cycle does not close it; a person pacing across it was seen in it)."""
        depths = np.arange(max(deepest_m - LANE_DEPTH_M, 0.5), deepest_m + LANE_BEYOND_M, 0.3)
        seen = self._cells_along(pose, tan, depths, self._swept_disc)
        until = now_s + SWEPT_KEEP_S
        # anywhere along its ray (its depth is loose: its ground contact, noisy, bounds it)
        ray = np.arange(0.5, deepest_m + LANE_BEYOND_M, CELL_M)
        back = self._back_until_s[self._cells_along(pose, tan, ray, _POINT)] > now_s
        back = back.reshape(tan.size, -1).any(axis=1)
        self._swept_until_s[seen] = until
        if outward.any():
            self._back_until_s[seen.reshape(tan.size, -1)[outward]] = until
        t = (tan[:, None] + reach[:, None] * _REACH_STEPS[None, :]).ravel()
        cells = self._cells_along(pose, np.unique(np.round(t, 2)), depths, self._lane_disc)
        if back.mean() >= 0.5:  # most of it is where one went back: it goes back and forth
            cells = cells[self._swept_until_s[cells] > now_s]
        self._lane_until_s[cells] = now_s + self.lane_keep_s

    def _cells_along(
        self, pose: Pose, tan: np.ndarray, depths: np.ndarray, disc: np.ndarray
    ) -> np.ndarray:
        """The cells of each direction ``tan`` over ``depths``, widened by ``disc`` (flat
        offsets; the result flat, per direction in order: ``tan.size`` rows of equal length)."""
        r = tan[:, None] * depths[None, :]  # (directions x depths), broadcast, not tiled
        centre = self._point_cells(pose, r, depths[None, :], clip=_DISC_CELLS).reshape(-1)
        return (centre[:, None] + disc[None, :]).ravel()  # a disc stays in its row

    # ------------------------------------------------------------------ the questions
    def _blocked(self, cells: np.ndarray, entry: np.ndarray, block: np.ndarray):
        """Per swept cell, where it stops the move: a surface; a surface or a live lane; a
        surface or space never seen."""
        occupied = self._evidence[cells] >= OCCUPIED
        surface = np.where(occupied, entry, np.inf)
        lane = np.where(occupied | (self._lane_until_s[cells] > self.now_s), entry, np.inf)
        return surface, lane, np.minimum(surface, np.where(self._seen[cells], np.inf, block))

    def clearance_m(self, pose: Pose, forward: float, right: float) -> tuple[float, float]:
        """How far the vehicle can move along the body-frame direction (``forward``,
        ``right``) before the leading half of its disc meets an occupied cell, and before it
        meets one or a cell never seen, beyond the allowance (both at most ``MAX_CHECK_M``)."""
        if math.hypot(forward, right) == 0.0 or not self._started:
            return MAX_CHECK_M, MAX_CHECK_M
        cells, entry, block = self._stencil(pose.yaw_rad).move(forward, right)
        known, _, unseen = self._blocked(self._base(pose) + cells, entry, block)
        return min(float(known.min()), MAX_CHECK_M), min(float(unseen.min()), MAX_CHECK_M)

    def axes_m(self, pose: Pose) -> tuple[tuple[float, float, float], ...]:
        """Right, left, forward and back at once (one gather for all four): how far to a
        surface, to a surface or a live lane, and to a surface or the unseen."""
        if not self._started:
            return ((MAX_CHECK_M,) * 3,) * 4
        st = self._stencil(pose.yaw_rad)
        cells, entry, block = st.axes
        per_axis = [
            np.minimum(a.reshape(4, st.axes_width).min(axis=1), MAX_CHECK_M)
            for a in self._blocked(self._base(pose) + cells, entry, block)
        ]
        return tuple(tuple(float(a[k]) for a in per_axis) for k in range(4))

    def occupied_count(self) -> int:
        return int((self.evidence >= OCCUPIED).sum())

    def state_codes(self) -> np.ndarray:
        """Per cell: bit 0 seen, bit 1 occupied, bit 2 in a live lane (uint8, rows north)."""
        code = self.seen.astype(np.uint8)
        code |= (self.evidence >= OCCUPIED).astype(np.uint8) << 1
        code |= (self.lane_until_s > self.now_s).astype(np.uint8) << 2
        return code
