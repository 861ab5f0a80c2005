"""The frontal stage's obstacle map, logged per frame in compact form (``map.npz`` in the run
folder): for each frame, the cells whose state changed (bit 0 seen, bit 1 occupied, bit 2 in
a mover's lane), the grid's origin, the pose and the clearances the moves were checked
against. :func:`replay` rebuilds the map as it was at every frame, so a flight's wrong cell
can be found and explained."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import astuple
from pathlib import Path

import numpy as np

from beesight.control.map_check import MapCheck
from beesight.control.obstacle_map import CELL_M, HALF_CELLS

log = logging.getLogger("beesight.companion")
# per frame: frame, time, origin north/east, pose north/east/yaw, then the clearances
FRAME_FIELDS = (
    "frame",
    "time_s",
    "origin_n_m",
    "origin_e_m",
    "north_m",
    "east_m",
    "yaw_rad",
    "right_m",
    "left_m",
    "forward_m",
    "back_m",
    "right_seen_m",
    "left_seen_m",
    "back_seen_m",
    "right_lane_m",
    "left_lane_m",
    "changes",
    "reset",
)


class MapLog:
    """A frame listener: ``on_frame`` after each processed frame, ``close`` at the end
    (``append``: a mission's later legs add to the file)."""

    def __init__(self, path: Path, frontal, append: bool = False) -> None:
        """``frontal``: the control stage's FrontalStage (its ``check`` is read each frame:
        a reset stage has a new map)."""
        self.path, self.frontal = path, frontal
        self._map = None
        self._prev = np.zeros((2 * HALF_CELLS) ** 2, np.uint8)
        self._rows: list[tuple] = []
        self._cells: list[np.ndarray] = []
        self._codes: list[np.ndarray] = []
        self._append = append

    def on_frame(self, event) -> None:
        check: MapCheck = self.frontal.check
        m = check.map
        if not m.measured:
            return
        reset = m is not self._map
        if reset:  # the first frame, or the stage was reset: a delta from nothing
            self._map, self._prev = m, np.zeros_like(self._prev)
        codes = m.state_codes().ravel()
        changed = np.flatnonzero(codes != self._prev).astype(np.uint16)
        self._prev = codes
        self._cells.append(changed)
        self._codes.append(codes[changed])
        p = check.pose
        self._rows.append(
            (event.index, event.capture_s, *m.origin_ne_m, p.north_m, p.east_m, p.yaw_rad)
            + astuple(check.clear)
            + (changed.size, float(reset))
        )

    def close(self) -> None:
        if not self._rows:
            return
        frames = np.array(self._rows, np.float64)
        cells = np.concatenate(self._cells)
        codes = np.concatenate(self._codes)
        if self._append and self.path.is_file():
            with np.load(self.path) as old:  # a later leg: its first frame is a full delta
                frames = np.concatenate([old["frames"], frames])
                cells = np.concatenate([old["cells"], cells])
                codes = np.concatenate([old["codes"], codes])
        try:
            np.savez_compressed(
                self.path,
                frames=frames,
                cells=cells,
                codes=codes,
                fields=np.array(FRAME_FIELDS),
                cell_m=CELL_M,
                half_cells=HALF_CELLS,
            )
        except OSError as exc:
            log.warning("cannot write the map log %s: %s", self.path, exc)


def replay(path: Path) -> Iterator[tuple[dict, np.ndarray]]:
    """Each logged frame's row (by ``FRAME_FIELDS``) and the map's cell states then (uint8,
    rows north from the origin's south edge, columns east)."""
    with np.load(path) as f:
        frames, cells, codes = f["frames"], f["cells"], f["codes"]
        n = 2 * int(f["half_cells"])
    state = np.zeros(n * n, np.uint8)
    at = 0
    for row in frames:
        values = dict(zip(FRAME_FIELDS, row.tolist(), strict=True))
        k = int(values["changes"])
        if values["reset"]:
            state[:] = 0
        state[cells[at : at + k]] = codes[at : at + k]
        at += k
        yield values, state.reshape(n, n).copy()
