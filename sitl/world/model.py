"""The world model of the harness: static and moving obstacles, materials, lights, start, goal.

Horizontal positions are (north, east) in metres; heights are metres above the ground (the
world's NED down is minus the height). Obstacles are oriented boxes (walls are boxes along a
segment) and vertical cylinders; each may move on a scripted, looping path. Pure values:
where something is at time t is a function of t alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

TextureKind = Literal["noise", "checker", "bricks", "plain", "brick", "grass", "gravel", "file"]


@dataclass(frozen=True)
class Material:
    """Appearance of a surface. ``texture_scale_m`` is the size of one texture tile in metres
    (textures have a fixed physical size, as real ones do). ``color_rgb`` tints the texture."""

    name: str
    texture: TextureKind = "noise"
    color_rgb: tuple[int, int, int] = (200, 200, 200)
    texture_scale_m: float = 2.0
    seed: int = 0
    file: str | None = None


@dataclass(frozen=True)
class Motion:
    """Scripted motion of an obstacle, as an offset (north, east) from its placed position.

    ``waypoints``: offsets visited in order at ``speed_m_s``; ``velocity``: constant
    ``velocity_ne_m_s`` for ``duration_s``. ``loop``: "cycle" (jump back / go round),
    "pingpong" (reverse), or "none" (stop at the end). Motion starts after ``start_delay_s``.
    """

    kind: Literal["waypoints", "velocity"]
    waypoints_ne_m: tuple[tuple[float, float], ...] = ()
    speed_m_s: float = 1.0
    velocity_ne_m_s: tuple[float, float] = (0.0, 0.0)
    duration_s: float = 1.0
    loop: Literal["cycle", "pingpong", "none"] = "cycle"
    start_delay_s: float = 0.0

    def _path(self) -> tuple[np.ndarray, np.ndarray]:
        """Polyline offsets (K, 2) from the origin and cumulative lengths (K,)."""
        if self.kind == "velocity":
            end = np.array(self.velocity_ne_m_s) * self.duration_s
            pts = np.array([[0.0, 0.0], end])
        else:
            pts = np.vstack([[0.0, 0.0], np.array(self.waypoints_ne_m, dtype=float)])
            if self.loop == "cycle":
                pts = np.vstack([pts, [[0.0, 0.0]]])
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        return pts, np.concatenate([[0.0], np.cumsum(seg)])

    def offset_at(self, t_s: float) -> tuple[float, float]:
        pts, cum = self._path()
        total = cum[-1]
        if total <= 0.0:
            return 0.0, 0.0
        speed = (
            float(np.linalg.norm(self.velocity_ne_m_s))
            if self.kind == "velocity"
            else self.speed_m_s
        )
        s = max(0.0, t_s - self.start_delay_s) * speed
        if self.loop == "none":
            s = min(s, total)
        elif self.loop == "pingpong":
            s = s % (2 * total)
            s = 2 * total - s if s > total else s
        else:
            s = s % total if self.kind == "waypoints" else (s % total)
        i = int(np.searchsorted(cum, s, side="right") - 1)
        i = min(max(i, 0), len(pts) - 2)
        f = (s - cum[i]) / (cum[i + 1] - cum[i]) if cum[i + 1] > cum[i] else 0.0
        p = pts[i] + f * (pts[i + 1] - pts[i])
        return float(p[0]), float(p[1])


def _moved(
    center_ne_m: tuple[float, float], motion: Motion | None, t_s: float
) -> tuple[float, float]:
    if motion is None:
        return center_ne_m
    dn, de = motion.offset_at(t_s)
    return center_ne_m[0] + dn, center_ne_m[1] + de


@dataclass(frozen=True)
class Box:
    """An oriented box standing on (or above) the ground: centre (north, east), size (length
    along its yaw, width across, height), yaw from north, bottom at ``base_m`` above ground."""

    center_ne_m: tuple[float, float]
    size_m: tuple[float, float, float]
    yaw_deg: float = 0.0
    base_m: float = 0.0
    material: str = "default"
    motion: Motion | None = None
    label: str = ""

    def center_at(self, t_s: float) -> tuple[float, float]:
        return _moved(self.center_ne_m, self.motion, t_s)


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder (a pillar)."""

    center_ne_m: tuple[float, float]
    radius_m: float
    height_m: float
    base_m: float = 0.0
    material: str = "default"
    motion: Motion | None = None
    label: str = ""

    def center_at(self, t_s: float) -> tuple[float, float]:
        return _moved(self.center_ne_m, self.motion, t_s)


def wall_box(
    from_ne_m: tuple[float, float],
    to_ne_m: tuple[float, float],
    thickness_m: float,
    height_m: float,
    material: str,
    motion: Motion | None = None,
    base_m: float = 0.0,
    label: str = "",
) -> Box:
    """A wall along the segment from -> to, as an oriented box."""
    dn, de = to_ne_m[0] - from_ne_m[0], to_ne_m[1] - from_ne_m[1]
    length = math.hypot(dn, de)
    center = ((from_ne_m[0] + to_ne_m[0]) / 2, (from_ne_m[1] + to_ne_m[1]) / 2)
    yaw = math.degrees(math.atan2(de, dn))
    return Box(center, (length, thickness_m, height_m), yaw, base_m, material, motion, label)


@dataclass(frozen=True)
class Lighting:
    """Ambient plus one directional light; ``direction_ned`` is where the light travels."""

    ambient: float = 0.5
    directional: float = 0.6
    direction_ned: tuple[float, float, float] = (0.3, 0.4, 1.0)
    sky_rgb: tuple[int, int, int] = (190, 205, 225)


@dataclass(frozen=True)
class Start:
    position_ned_m: tuple[float, float, float] = (0.0, 0.0, -1.5)
    yaw_deg: float = 0.0


DEFAULT_DURATION_S = 40.0  # a flight's avoidance seconds when neither the user nor the world says


def flight_duration_s(world: World, duration_s: float | None) -> float:
    """The user's duration, else the world's goal's ``time_limit_s``, else the default."""
    if duration_s is not None:
        return duration_s
    limit = world.goal.time_limit_s if world.goal is not None else None
    return limit if limit is not None else DEFAULT_DURATION_S


@dataclass(frozen=True)
class Goal:
    """Where a flight succeeds. A circle: reached within ``radius_m`` (horizontally) of the
    centre. A gate (``gate_half_width_m`` set): a finish line through the centre, square to
    the line from ``from_ne_m`` (the world's start), reached when the vehicle crosses it
    within ``gate_half_width_m`` of the centre; for open ground, where the task is to cross a
    field, not to find a point (a vehicle holding its heading ends wherever its sidesteps
    took it; going to a point is a mission's ``fly_to``)."""

    center_ne_m: tuple[float, float]
    radius_m: float = 1.5
    gate_half_width_m: float | None = None
    from_ne_m: tuple[float, float] = (0.0, 0.0)
    # how long a flight of this world may take, where waiting is part of the task (moving
    # obstacles that must pass): the flight's duration when none is given
    time_limit_s: float | None = None

    def _axes(self, position_ne_m) -> tuple[float, float]:
        """(to go along the start-to-centre line, across it) from ``position_ne_m``, m."""
        dn = self.center_ne_m[0] - self.from_ne_m[0]
        de = self.center_ne_m[1] - self.from_ne_m[1]
        length = math.hypot(dn, de) or 1.0
        rn, re_ = self.center_ne_m[0] - position_ne_m[0], self.center_ne_m[1] - position_ne_m[1]
        return (rn * dn + re_ * de) / length, (rn * de - re_ * dn) / length

    def reached(self, position_ne_m) -> bool:
        if self.gate_half_width_m is None:
            return self.remaining_m(position_ne_m) < self.radius_m
        along, across = self._axes(position_ne_m)
        return along <= 0.0 and abs(across) <= self.gate_half_width_m

    def gate_ends_ne_m(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The finish line's two ends (a gate)."""
        dn = self.center_ne_m[0] - self.from_ne_m[0]
        de = self.center_ne_m[1] - self.from_ne_m[1]
        k = (self.gate_half_width_m or 0.0) / (math.hypot(dn, de) or 1.0)
        (n, e) = self.center_ne_m
        return (n - de * k, e + dn * k), (n + de * k, e - dn * k)

    def remaining_m(self, position_ne_m) -> float:
        """How far the goal still is: to the centre (circle), along the track (gate)."""
        if self.gate_half_width_m is None:
            return math.hypot(
                self.center_ne_m[0] - position_ne_m[0], self.center_ne_m[1] - position_ne_m[1]
            )
        return max(0.0, self._axes(position_ne_m)[0])


@dataclass(frozen=True)
class World:
    name: str
    description: str
    materials: dict[str, Material]
    boxes: tuple[Box, ...]
    cylinders: tuple[Cylinder, ...]
    ground_material: str
    ceiling_height_m: float | None
    ceiling_material: str | None
    lighting: Lighting
    start: Start
    goal: Goal | None
    source: str = "<code>"
    extent_ne_m: tuple[tuple[float, float], tuple[float, float]] = field(
        default=((-20.0, 20.0), (-20.0, 20.0))
    )

    @property
    def moving(self) -> tuple[Box | Cylinder, ...]:
        return tuple(o for o in (*self.boxes, *self.cylinders) if o.motion is not None)

    def obstacle_positions(self, t_s: float) -> dict[str, tuple[float, float]]:
        """Where each moving obstacle's centre is at ``t_s``, by label."""
        return {o.label: o.center_at(t_s) for o in self.moving}
