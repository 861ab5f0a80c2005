"""The frontal stage's search while held short of something (beesight's addition to the
paper; control.frontal): held with no clear way known, the vehicle slides along what it is
held short of, its sidestep's parallax measuring what is ahead again, until a way opens,
both sides are searched (boxed in: blocked), or it was boxed in before it could move at all
(then it backs off once along the way it came and approaches again, measuring anew)."""

from __future__ import annotations

import math
from collections.abc import Callable

from beesight.control.config import FrontalConfig
from beesight.control.depth_profile import SIDE_HELD_M, SIDE_SAFE_M, DepthProfile
from beesight.control.map_check import CREEP_M_S
from beesight.control.types import Phase

MOVED_RECENT_S = 8.0  # something moved on a side within this: not searched toward first
KEEP_MARGIN_M = 0.1  # held nearer than the stop distance less this (a wall ahead slanting toward
KEEP_BACK_M_S = 0.15  # the way it slides), it eases back at up to this: sliding along a wall
# at the stop distance, the wall beside the sides stays beyond SIDE_SAFE_M (the faster search)
REAPPROACH_M = 1.0  # boxed in where it was held (both sides closed at once): back off this far
REAPPROACH_STILL_M = 0.3  # (searched less than this since held) and approach again, once


class HeldSearch:
    """Where the search is: ``side`` it slides toward (+1 right, -1 left, 0 none),
    ``offset_m`` from where it was held (+ right), the sides ``tried``, the farthest it got
    (``searched_m``), and the one back-off to look again (``back_from``: travel and time)."""

    def __init__(
        self, cfg: FrontalConfig, limit: Callable[[int, bool], float] = lambda _d, _c: math.inf
    ) -> None:
        """``limit(direction, coming)``: the fastest sideways speed the map allows that way
        (``coming``: something is coming at the vehicle)."""
        self.cfg = cfg
        self.limit = limit
        self.side = 0
        self.back_from: tuple[float, float] | None = None
        self.clear()

    def clear(self) -> None:
        """A new search, with its back-off (``side`` and a back-off under way are kept)."""
        self.offset_m, self.tried, self.searched_m, self.eased_m = 0.0, set(), 0.0, 0.0
        self.reapproached = False

    def forget(self) -> None:
        """Nothing known ahead any more: no search, no side, no back-off."""
        self.clear()
        self.side, self.back_from = 0, None

    @property
    def can_back_off(self) -> bool:
        return self.cfg.retreat_max_m > 0.0 and self.cfg.retreat_speed_m_s > 0.0

    def step(self, right_m_s: float, dt_s: float) -> None:
        self.offset_m += right_m_s * dt_s
        self.searched_m = max(self.searched_m, abs(self.offset_m))

    def slide(self, direction: int, speed_m_s: float, dt_s: float) -> None:
        """A held evade toward a way that reads clear (often only unseen, beyond the view's
        edge at the stop distance): part of the search, at most ``remeasure_max_m`` that way."""
        if self.side == 0:  # a new search (a moving evade leaves its side, at 0 m)
            self.offset_m, self.searched_m = 0.0, 0.0
        self.side = direction
        self.step(direction * speed_m_s, dt_s)
        if direction * self.offset_m >= self.cfg.remeasure_max_m:
            self.tried.add(direction)

    def backing(self, travel_m: float, now_s: float) -> bool | None:
        """Backing off to look again: True while it goes on (as far as it measures having
        moved, or as long as that takes: held by wind), False the frame it ends (the search
        starts over), None when not backing."""
        if self.back_from is None:
            return None
        back_m = min(REAPPROACH_M, self.cfg.retreat_max_m)
        from_m, from_s = self.back_from
        if (
            travel_m - from_m < back_m
            and now_s - from_s < 2.0 * back_m / self.cfg.retreat_speed_m_s
        ):
            return True
        self.back_from, self.tried, self.side = None, set(), 0
        return False

    def keep_distance_m_s(self, ahead_m: float, dt_s: float) -> float:
        """Held and sliding: the forward speed (<= 0) that eases back to the stop distance
        from what is ahead when it has come nearer (a wall slanting toward the way it slides,
        a drift), so what it slides along stays where the sides are judged from; at most
        ``retreat_max_m`` in all during a search (behind it, it has not looked lately)."""
        cfg = self.cfg
        short = cfg.stop_distance_m - KEEP_MARGIN_M - ahead_m
        if short <= 0.0 or not self.can_back_off or self.eased_m >= cfg.retreat_max_m:
            return 0.0
        speed = min(KEEP_BACK_M_S, short, cfg.retreat_speed_m_s)
        self.eased_m += speed * dt_s
        return -speed

    def side_speed(
        self, beside: DepthProfile, direction: int, fast_m_s: float, coming: bool = False
    ) -> float:
        """How fast a held vehicle may sidestep toward ``direction``: 0 where something is
        nearer than ``SIDE_HELD_M`` just beside the swept band (closed), the re-measure speed
        where something is nearer than ``SIDE_SAFE_M`` (it stops within what it can see, a
        wall beside entering the view at its edge), else ``fast_m_s``."""
        hw = self.cfg.path_half_width_m
        if beside.side_closed(direction, hw, SIDE_HELD_M):
            return 0.0
        mapped = self.limit(direction, coming)
        if mapped < CREEP_M_S:
            return 0.0  # the map closes it: a wall or a column beside, out of view, or unseen
        if beside.side_closed(direction, hw, SIDE_SAFE_M):
            return min(fast_m_s, self.cfg.remeasure_speed_m_s, mapped)
        return min(fast_m_s, mapped)

    def remeasure(
        self,
        open_side: int,
        beside: DepthProfile,
        coming: bool,
        moved_at: tuple[int, float, float],
        travel_m: float,
        now_s: float,
        dt_s: float,
    ) -> tuple[float, Phase]:
        """Held short: (lateral speed, phase). Slide toward ``open_side`` (or on the way it
        was going), at most ``remeasure_max_m`` each way from where it stopped, never toward
        a side where something moved lately first; then the other side; then blocked, or,
        boxed in before it could move, back off once (``RETREATING``)."""
        cfg = self.cfg
        if self.side == 0:
            self.side, self.offset_m = open_side, 0.0
            if not self.tried:
                self.searched_m = 0.0
        moved, _, moved_s = moved_at
        recent = moved and now_s - moved_s <= MOVED_RECENT_S
        if recent and self.side == moved and -moved not in self.tried:
            self.side, self.offset_m = -moved, 0.0  # not toward what moves there
        # something coming closer (looming): get out of its way at the evade speed
        fast = cfg.evade_speed_m_s if coming else cfg.remeasure_speed_m_s
        speed = self.side_speed(beside, self.side, fast, coming)
        if self.side * self.offset_m >= cfg.remeasure_max_m or speed <= 0.0:
            self.tried.add(self.side)
            if -self.side in self.tried:
                if (
                    not self.reapproached
                    and self.can_back_off
                    and self.searched_m < REAPPROACH_STILL_M
                ):
                    # boxed in where it stopped (a narrow place): what it measured on the way
                    # in may be wrong (a narrow corridor's walls mis-tracked into the path)
                    self.reapproached, self.back_from = True, (travel_m, now_s)
                    return 0.0, Phase.RETREATING
                return 0.0, Phase.BLOCKED
            self.side = -self.side
            speed = self.side_speed(beside, self.side, fast, coming)
        self.step(self.side * speed, dt_s)
        return self.side * speed, Phase.REMEASURING
