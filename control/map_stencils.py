"""The obstacle map's cell geometry (control.obstacle_map): the grid's cells, discs of cells,
and the stencils of cells a frame's free rays and a move's swept disc cover, turned to one
heading. Pure."""

from __future__ import annotations

import math

import numpy as np

CELL_M = 0.1
HALF_CELLS = 104  # the grid spans +-10.4 m around its origin
STEP_M = 0.1  # a move is checked in steps of this
MAX_CHECK_M = 2.5
DIRECTION_BINS = 72  # a move's direction, to the nearest 5 degrees, picks its stencil
STEPS = np.round(np.arange(0.0, MAX_CHECK_M + 1e-9, STEP_M), 6)
AXES = ((0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (-1.0, 0.0))  # right, left, forward, back


def flat_offsets(disc: np.ndarray) -> np.ndarray:
    """A disc's cells (metres, forward and right) as flat offsets in the grid."""
    i, j = np.round(disc / CELL_M).astype(np.intp).T
    return i * (2 * HALF_CELLS) + j


def disc_cells(radius_m: float) -> np.ndarray:
    """The cells within ``radius_m`` of a cell (forward and right, metres)."""
    r = int(math.ceil(radius_m / CELL_M))
    i, j = np.mgrid[-r : r + 1, -r : r + 1]
    keep = np.hypot(i, j) * CELL_M <= radius_m + 1e-9
    return np.stack([i[keep], j[keep]], axis=1).astype(np.float64) * CELL_M


class Stencils:
    """The cells a frame's free rays and a move's swept disc cover, as flat offsets from the
    vehicle's cell, turned to one heading (numpy's per-call overhead, not the arithmetic, is
    the cost of a few thousand cells: they are computed once per heading). A move is its
    swept cells, each with the distance at which the disc's leading half first covers it
    and the distance at which, unseen, it blocks (the first step beyond the allowance while
    the disc still covers it; inf: never)."""

    def __init__(self, yaw_rad: float, own, ray_r, ray_f, disc, allowance_m: float) -> None:
        self.yaw_rad = yaw_rad
        self._c, self._s = math.cos(yaw_rad), math.sin(yaw_rad)
        self.own = self.flat(own[:, 1], own[:, 0])
        self.rays = self.flat(ray_r, ray_f)
        self._disc = disc
        self._beyond_m = float(STEPS[np.argmax(allowance_m < STEPS)])
        self._moves: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        moves = [self.move(f, r) for f, r in AXES]
        width = max(m[0].size for m in moves)  # padded alike (the vehicle's own cell, never)

        def padded(k: int, fill) -> np.ndarray:
            return np.concatenate(
                [
                    np.concatenate([m[k], np.full(width - m[k].size, fill, m[k].dtype)])
                    for m in moves
                ]
            )

        self.axes = (padded(0, 0), padded(1, np.inf), padded(2, np.inf))
        self.axes_width = width

    def flat(self, right_m: np.ndarray, forward_m: np.ndarray) -> np.ndarray:
        north = forward_m * self._c - right_m * self._s
        east = forward_m * self._s + right_m * self._c
        i, j = np.rint(north / CELL_M).astype(np.intp), np.rint(east / CELL_M).astype(np.intp)
        return i * (2 * HALF_CELLS) + j

    def move(self, forward: float, right: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(cells, entry m, unseen-block m) of the disc swept along a body direction."""
        k = int(round(math.atan2(right, forward) / (2 * math.pi) * DIRECTION_BINS))
        k %= DIRECTION_BINS
        if k not in self._moves:
            a = 2 * math.pi * k / DIRECTION_BINS
            f, r = round(math.cos(a), 9), round(math.sin(a), 9)
            d = self._disc
            lead = d[d[:, 0] * f + d[:, 1] * r > 0.0]
            pf = (STEPS[:, None] * f + lead[None, :, 0]).ravel()
            pr = (STEPS[:, None] * r + lead[None, :, 1]).ravel()
            at = np.repeat(STEPS, lead.shape[0])
            cells, inverse = np.unique(self.flat(pr, pf), return_inverse=True)
            entry = np.full(cells.size, np.inf)
            leave = np.full(cells.size, -np.inf)
            np.minimum.at(entry, inverse, at)
            np.maximum.at(leave, inverse, at)
            b = self._beyond_m
            block = np.where(leave >= b, np.maximum(entry, b), np.inf)
            self._moves[k] = (cells, entry, block)
        return self._moves[k]
