"""Every move the frontal stage commands, checked against the local obstacle map
(control.obstacle_map): the stage asks which sides are closed and how fast it may move each
way, and its final command is bounded so that the disc the vehicle sweeps over its stopping
distance stays clear of surfaces, and goes into space the camera never saw only at
``unseen_speed_m_s`` (0: not at all, PX4's ``CP_GO_NO_DATA = 0``). Forward, a mover's lane
stops it ``stop_distance_m`` short (the depth profile, what the camera sees now, judges the
surfaces ahead)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beesight.control.config import FrontalConfig
from beesight.control.obstacle_map import LANE_RADIUS_M, MAX_REACH_TAN, ObstacleMap
from beesight.control.shaping import stopping_speed_m_s
from beesight.control.types import Guard, Pose

MARGIN_M = 0.05  # kept from a closed cell beyond the disc's own margin
SIDE_CLOSED_M = 0.15  # a side whose clearance is less is closed to every sideways move
CREEP_M_S = 0.05  # less, a move is no move (a side the map allows less is closed)
MOVER_MIN_Y = 0.03  # a mover's lowest sample must be this far below the horizon to place it


@dataclass(frozen=True)
class Clearances:
    """How far each way (body frame) the swept disc is clear, metres (<= MAX_CHECK_M): of
    surfaces and lanes, and (``*_seen_m``) also of space never seen beyond the allowance."""

    right_m: float
    left_m: float
    forward_m: float
    back_m: float
    right_seen_m: float
    left_seen_m: float
    back_seen_m: float
    right_lane_m: float = math.inf  # ... and of surfaces and live lanes, sideways
    left_lane_m: float = math.inf


OPEN = Clearances(*(math.inf,) * 9)


class MapCheck:
    """``observe`` each frame (after the stage has its points), then ask."""

    def __init__(self, cfg: FrontalConfig) -> None:
        self.cfg = cfg
        self.map = ObstacleMap(cfg.path_half_width_m, cfg.unseen_allowance_m, cfg.lane_keep_s)
        self.pose = Pose(0.0, 0.0, 0.0)
        self.clear = OPEN

    def observe(
        self,
        pose: Pose | None,
        moved_m: tuple[float, float],
        timestamp_s: float,
        ahead,
        surface: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        height_m: float | None,
        moving: bool,
        inward: bool = False,
    ) -> None:
        """``pose``: the autopilot's (None: dead-reckoned from ``moved_m``, forward and right
        since the last frame, on the last heading). ``moving``: the stage saw something move
        across the image centre (two frames running): its lane is marked where the frame
        places it. ``inward``: something beside moves toward the path: its lane is marked
        too (unless ``inward_lanes`` is off). A lane reaches as far across as the mover goes
        while it is kept, at the speed it is seen moving, and one moving toward the path at
        least across it (``_reach``)."""
        if not self.cfg.map_enabled:
            return
        if pose is None:
            p = self.pose
            c, s = math.cos(p.yaw_rad), math.sin(p.yaw_rad)
            f, r = moved_m
            pose = Pose(p.north_m + f * c - r * s, p.east_m + f * s + r * c, p.yaw_rad)
        self.pose = pose
        measured = None
        movers = []
        if ahead is not None and ahead.count:
            measured = (ahead.x, ahead.forward_m)
        inward = inward and self.cfg.inward_lanes
        if (moving or inward) and ahead is not None and height_m is not None:
            movers = self._movers(ahead, height_m)
        if measured is None and not self.map.measured:
            return  # no depth measured yet (no velocity known): the map has nothing to say
        self.map.update(pose, timestamp_s, surface, measured, movers)
        right, left, forward, back = self.map.axes_m(pose)
        # lanes hold only forward moves; ahead is in view: what is unseen there is only far
        self.clear = Clearances(
            right[0], left[0], forward[1], back[0], right[2], left[2], back[2], right[1], left[1]
        )

    def _movers(self, ahead, height_m: float) -> list[tuple]:
        """Each group of samples moving alike (``ahead.moving_low_y``, its lowest part, tells
        them apart) placed at its own deepest place: (tan, reach, deepest m, outward)."""
        low_y = ahead.moving_low_y
        out = []
        for y in np.unique(low_y[low_y > MOVER_MIN_Y]):
            deepest_m = height_m / float(y)
            if deepest_m > self.cfg.lookahead_m:
                continue  # farther, the place is too loose to keep
            sel = low_y == y
            tan = ahead.moving_tan[sel]
            rate = ahead.moving_tan_rate_s[sel]
            reach, outward = self._reach(ahead.velocity, tan, rate, deepest_m)
            out.append((tan, reach, deepest_m, outward))
        return out

    def _reach(
        self, v, tan: np.ndarray, rate: np.ndarray, deepest_m: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """How far across (tan) each moving sample goes while its lane is kept: its flow less
        what the vehicle's own translation gives a static point at the mover's deepest place
        (the flow of a static point at depth Z is (x Tz - Tx) / Z in tan/s; hovering, all of
        it is the mover's), times ``lane_keep_s``; and one moving toward the path goes at
        least across it (a person walking toward the path will cross it: yield to them).
        With it, which samples move away from the path (control.obstacle_map: one seen where
        such a one was goes back and forth)."""
        own = rate - (tan * v.forward_m_s - v.right_m_s) / deepest_m
        reach = own * self.cfg.lane_keep_s
        across = np.abs(tan) + (self.cfg.path_half_width_m + LANE_RADIUS_M) / deepest_m
        inward = own * tan < 0.0
        reach = np.where(inward, np.sign(own) * np.maximum(np.abs(reach), across), reach)
        return np.clip(reach, -MAX_REACH_TAN - across, MAX_REACH_TAN + across), own * tan > 0.0

    # ------------------------------------------------------------------ the questions
    def _speed(self, clearance_m: float, margin_m: float = MARGIN_M) -> float:
        if math.isinf(clearance_m):
            return math.inf
        cfg = self.cfg
        return stopping_speed_m_s(clearance_m - margin_m, cfg.braking_m_s2, cfg.reaction_time_s)

    def _limit(self, known_m: float, seen_m: float, coming: bool) -> float:
        """The fastest speed that stops short of a surface, and beyond the allowance into
        space never seen goes at most ``unseen_speed_m_s`` (``coming``: something is coming
        at the vehicle, and being hit is the surer harm: only surfaces count)."""
        known = self._speed(known_m)
        if coming:
            return known
        return min(known, max(self._speed(seen_m), self.cfg.unseen_speed_m_s))

    def side_closed(self, direction: int, coming: bool = False) -> bool:
        """No sideways move that way at all (a wall or a column near; with
        ``unseen_speed_m_s = 0``, the unseen near too)."""
        c = self.clear
        known, seen = (c.right_m, c.right_seen_m) if direction > 0 else (c.left_m, c.left_seen_m)
        strict = self.cfg.unseen_speed_m_s <= 0.0 and not coming
        return known < SIDE_CLOSED_M or (strict and seen < SIDE_CLOSED_M)

    def seen_clear_m(self, direction: int) -> float:
        """How far a sideways move that way is seen clear: of surfaces, of live lanes (where
        something moved) and of space never seen (0 with the map off: nothing is known)."""
        if not self.cfg.map_enabled or self.clear is OPEN:
            return 0.0
        c = self.clear  # (``*_seen_m`` counts surfaces too, and so does ``*_lane_m``)
        if direction > 0:
            return min(c.right_seen_m, c.right_lane_m)
        return min(c.left_seen_m, c.left_lane_m)

    def lateral_m_s(self, direction: int, coming: bool = False) -> float:
        """The fastest sideways speed that way (see ``_limit``)."""
        c = self.clear
        if direction > 0:
            return self._limit(c.right_m, c.right_seen_m, coming)
        return self._limit(c.left_m, c.left_seen_m, coming)

    def forward_m_s(self) -> float:
        """The fastest forward speed that stops ``stop_distance_m`` short of a mover's lane."""
        return self._speed(self.clear.forward_m, self.cfg.stop_distance_m)

    def bound(
        self, forward_m_s: float, right_m_s: float, guard: Guard, coming: bool = False
    ) -> tuple[float, float, Guard]:
        """The command with each component, and a diagonal as a whole, within the map's
        clear space (a component cut to what stops in time; a diagonal that would meet
        something loses its sideways part)."""
        if not self.cfg.map_enabled or self.clear is OPEN:
            return forward_m_s, right_m_s, guard
        f, r = forward_m_s, right_m_s
        if r != 0.0:
            d = 1 if r > 0 else -1
            r = d * min(abs(r), self.lateral_m_s(d, coming))
        if f > 0.0:
            f = min(f, self.forward_m_s())
        elif f < 0.0:
            f = -min(-f, self._limit(self.clear.back_m, self.clear.back_seen_m, coming))
        if f > 0.0 and abs(r) > CREEP_M_S:
            known_m, seen_m = self.map.clearance_m(self.pose, f, r)
            if self._limit(known_m, seen_m, coming) < math.hypot(f, r):
                r = 0.0
        if abs(r) < CREEP_M_S <= abs(right_m_s):
            r = 0.0
        if f < CREEP_M_S <= forward_m_s:
            f = 0.0
        bounded = abs(f - forward_m_s) + abs(r - right_m_s) > 1e-3
        if bounded and guard is Guard.NORMAL:
            guard = Guard.BRAKING_AHEAD if f < forward_m_s else Guard.EVADING_AHEAD
        return f, r, guard
