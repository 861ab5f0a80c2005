"""Distance from a point to the world's obstacle surfaces at a time: collisions and clearance.

Signed distances (negative inside) to oriented boxes and vertical cylinders, vectorised over
the obstacles with numpy; moving obstacles are placed at time t first. Pure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beesight.sitl.world.model import World


@dataclass(frozen=True)
class Nearest:
    distance_m: float
    label: str


class WorldGeometry:
    """Distance queries against one world. Points are NED metres (down = minus height)."""

    def __init__(self, world: World) -> None:
        self.world = world
        boxes = world.boxes
        self._box_labels = [b.label for b in boxes]
        self._box_c = np.array([b.center_ne_m for b in boxes], float).reshape(-1, 2)
        self._box_half = np.array(
            [(b.size_m[0] / 2, b.size_m[1] / 2, b.size_m[2] / 2) for b in boxes], float
        ).reshape(-1, 3)
        self._box_zc = np.array([b.base_m + b.size_m[2] / 2 for b in boxes], float)
        self._box_half_axes = [np.ascontiguousarray(a) for a in self._box_half.T]
        yaw = np.radians([b.yaw_deg for b in boxes])
        self._box_cos, self._box_sin = np.cos(yaw), np.sin(yaw)
        self._box_moving = [i for i, b in enumerate(boxes) if b.motion is not None]
        cyl = world.cylinders
        self._cyl_labels = [c.label for c in cyl]
        self._cyl_c = np.array([c.center_ne_m for c in cyl], float).reshape(-1, 2)
        self._cyl_r = np.array([c.radius_m for c in cyl], float)
        self._cyl_half_h = np.array([c.height_m / 2 for c in cyl], float)
        self._cyl_zc = np.array([c.base_m + c.height_m / 2 for c in cyl], float)
        self._cyl_moving = [i for i, c in enumerate(cyl) if c.motion is not None]

    def _centres(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        box_c, cyl_c = self._box_c, self._cyl_c
        if self._box_moving:
            box_c = box_c.copy()
            for i in self._box_moving:
                box_c[i] = self.world.boxes[i].center_at(t_s)
        if self._cyl_moving:
            cyl_c = cyl_c.copy()
            for i in self._cyl_moving:
                cyl_c[i] = self.world.cylinders[i].center_at(t_s)
        return box_c, cyl_c

    def obstacle_distances_m(self, point_ned_m, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances to every box and every cylinder at ``t_s``."""
        n, e, d = (float(v) for v in point_ned_m)
        up = -d
        box_c, cyl_c = self._centres(t_s)
        dn, de = n - box_c[:, 0], e - box_c[:, 1]
        # per axis, not stacked: a handful of small arrays, where numpy's calls cost more
        # than its arithmetic (the same operations in the same order as norm and max)
        half = self._box_half_axes
        qx = np.abs(self._box_cos * dn + self._box_sin * de) - half[0]
        qy = np.abs(-self._box_sin * dn + self._box_cos * de) - half[1]
        qz = np.abs(up - self._box_zc) - half[2]
        ox, oy, oz = np.maximum(qx, 0.0), np.maximum(qy, 0.0), np.maximum(qz, 0.0)
        box = np.sqrt(ox * ox + oy * oy + oz * oz) + np.minimum(
            np.maximum(np.maximum(qx, qy), qz), 0.0
        )
        radial = np.hypot(n - cyl_c[:, 0], e - cyl_c[:, 1]) - self._cyl_r
        vertical = np.abs(up - self._cyl_zc) - self._cyl_half_h
        orad, over = np.maximum(radial, 0.0), np.maximum(vertical, 0.0)
        cyl = np.sqrt(orad * orad + over * over) + np.minimum(np.maximum(radial, vertical), 0.0)
        return box, cyl

    def nearest(self, point_ned_m, t_s: float, include_ground: bool = False) -> Nearest:
        """The nearest obstacle surface (walls, boxes, pillars; optionally ground and ceiling)."""
        box, cyl = self.obstacle_distances_m(point_ned_m, t_s)
        best = Nearest(math.inf, "")
        if box.size:
            i = int(np.argmin(box))
            best = Nearest(float(box[i]), self._box_labels[i])
        if cyl.size:
            i = int(np.argmin(cyl))
            if cyl[i] < best.distance_m:
                best = Nearest(float(cyl[i]), self._cyl_labels[i])
        up = -float(point_ned_m[2])
        if self.world.ceiling_height_m is not None:
            to_ceiling = self.world.ceiling_height_m - up
            if include_ground and to_ceiling < best.distance_m:
                best = Nearest(to_ceiling, "ceiling")
        if include_ground and up < best.distance_m:
            best = Nearest(up, "ground")
        return best

    def ray_m(self, origin_ned_m, direction_ne, t_s: float) -> float:
        """Distance along a horizontal ray (unit ``direction_ne``) from ``origin_ned_m`` to
        the first box or cylinder at ``t_s`` whose height spans the ray's (0 from inside;
        inf if none): slabs in each box's frame, a quadratic per cylinder, all at once."""
        n, e, d = (float(v) for v in origin_ned_m)
        dn, de = (float(v) for v in direction_ne)
        up = -d
        box_c, cyl_c = self._centres(t_s)
        best = math.inf
        if len(box_c):
            on, oe = n - box_c[:, 0], e - box_c[:, 1]
            cos, sin = self._box_cos, self._box_sin
            o = np.stack([cos * on + sin * oe, -sin * on + cos * oe])  # (2, N) box frame
            v = np.stack([cos * dn + sin * de, -sin * dn + cos * de])
            half = self._box_half[:, :2].T
            with np.errstate(divide="ignore", invalid="ignore"):
                t1, t2 = (-half - o) / v, (half - o) / v
            flat = np.abs(v) < 1e-12  # parallel to a slab: inside it or never
            t_lo = np.where(flat, np.where(np.abs(o) <= half, -np.inf, np.inf), np.minimum(t1, t2))
            t_hi = np.where(flat, np.where(np.abs(o) <= half, np.inf, -np.inf), np.maximum(t1, t2))
            enter, leave = t_lo.max(axis=0), t_hi.min(axis=0)
            level = np.abs(up - self._box_zc) <= self._box_half[:, 2]
            hit = level & (leave >= np.maximum(enter, 0.0))
            if hit.any():
                best = float(np.maximum(enter[hit], 0.0).min())
        if len(cyl_c):
            on, oe = n - cyl_c[:, 0], e - cyl_c[:, 1]
            b = dn * on + de * oe
            c = on * on + oe * oe - self._cyl_r**2
            disc = b * b - c
            level = np.abs(up - self._cyl_zc) <= self._cyl_half_h
            hit = level & (disc >= 0.0) & ((c <= 0.0) | (b < 0.0))
            if hit.any():
                s = np.where(c[hit] <= 0.0, 0.0, -b[hit] - np.sqrt(disc[hit]))
                best = min(best, float(s.min()))
        return best

    def distance_m(self, point_ned_m, t_s: float, include_ground: bool = False) -> float:
        return self.nearest(point_ned_m, t_s, include_ground).distance_m

    def collides(self, point_ned_m, t_s: float, radius_m: float) -> bool:
        """Whether a sphere of ``radius_m`` at the point touches an obstacle (not the ground)."""
        return self.distance_m(point_ned_m, t_s) < radius_m
