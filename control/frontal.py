"""The frontal stage: never fly into what is ahead (beesight's addition to the paper).

The paper's fuzzy models read three flow magnitudes; a pillar, a post or a wall straight ahead
barely changes them (it sits at the focus of expansion), and none of the three models has a
rule for it. This stage keeps a short memory of the surface points the vision stage measures
ahead (:mod:`vision.ahead`: looming while flying forward, parallax while sidestepping), moved
with the vehicle's own motion, and reads from it a depth profile: for each lateral offset,
the nearest surface ahead. Then, after the fuzzy model:

- **brake**: forward speed capped so that reacting (``reaction_time_s``) and braking
  (``braking_m_s2``) stops ``stop_distance_m`` short of the nearest surface in the path (the
  lateral band the vehicle sweeps, ``path_half_width_m`` each side);
- **evade**: a surface in the path nearer than ``evade_distance_m`` is sidestepped, toward the
  nearest lateral offset whose path is clear (so away from the side where what is ahead
  concentrates), never into a surface beside the vehicle;
- **re-measure**: held short with no clear way known, the vehicle slides along what it is
  held short of, on the way it was evading, else toward the more open side; its parallax
  measures what is ahead again, and it goes on when a way opens. Held, a side is closed only
  by what a sideways move would touch (``SIDE_HELD_M``); where something is near beside
  (``SIDE_SAFE_M``) it slides at ``remeasure_speed_m_s``, else toward a way that reads
  clear at the evade speed; nearer than the stop distance it eases back to it. Only when it
  has searched ``remeasure_max_m`` each side (or a side is closed) is it ``blocked`` (boxed
  in: ahead and both sides); boxed in before it could move at all, it first backs off
  ``REAPPROACH_M`` and approaches again.
- **head-on**: something expanding in the centre of the image faster than
  ``looming_evade_s`` to contact (a moving obstacle, which a static-world depth misreads) is
  sidestepped the same way; with no side free, the vehicle backs away along the way it came
  (``retreat_speed_m_s``, at most ``retreat_max_m``): the only move the paper's forward-only
  robot lacks against "a car coming toward the robot".
- **moving things**: something moving across the image centre holds the vehicle until it has
  passed; something moving on one side is stepped away from; and a vehicle boxed in by
  something that moved forgets what it measured (a static-world depth of a moving thing is
  wrong) once nothing has moved for ``MOVED_QUIET_S``, and measures again at a creep.

Stateful, I/O-free; the heading is held throughout (the paper's sidestep).
"""

from __future__ import annotations

import math

import numpy as np

from beesight.control.config import FrontalConfig
from beesight.control.depth_profile import (
    BIN_M,
    CREDIBLE,
    SIDE_HELD_M,
    SIDE_SAFE_M,
    SPAN_M,
    DepthProfile,
    surface_points,
)
from beesight.control.shaping import Streak
from beesight.control.types import Course, Guard, Phase
from beesight.vision.types import RegionFlow

MAX_POINTS = 4000
MEMORY_MAX_S = 12.0  # however still the vehicle, a point older than this is forgotten
CREEP_M_S = 0.05  # a braking cap below this is a stop
MOVING_SAMPLES = 5  # samples moving across the image centre, two frames running: hold
LOOMING_MAX_FORWARD_M_S = 0.3  # looming is watched below this forward speed
RETURN_DEADBAND_M = 0.15
MIN_AHEAD_M = 0.3  # nearer surfaces are beside the camera (out of view), not in the path
BESIDE_KEEP_M = 1.5  # points this near, outside the swept band, are kept until passed: they
# are leaving the view, cannot be measured again, and are what closes a side
MOVED_QUIET_S = 2.0  # blocked by something that moved: once nothing has moved for this long,
MOVED_RECENT_S = 8.0  # (and it moved within this), what is remembered is not trusted: start over
MOVED_KEEP_M = 3.0  # no return toward a side where something moved within this much flight
CAREFUL_M = 1.0  # after forgetting, this far at the re-measure speed: nothing is known ahead
KEEP_MARGIN_M = 0.1  # held nearer than the stop distance less this (a wall ahead slanting toward
KEEP_BACK_M_S = 0.15  # the way it slides), it eases back at up to this: sliding along a wall
# at the stop distance, the wall beside the sides stays beyond SIDE_SAFE_M (the faster search)
REAPPROACH_M = 1.0  # boxed in where it was held (both sides closed at once): back off this far
REAPPROACH_STILL_M = 0.3  # (sidestepped less than this since held) and approach again, once


class FrontalStage:
    """See the module docstring. ``observe`` each frame, then ``shape`` the command."""

    def __init__(self, cfg: FrontalConfig) -> None:
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        self._clear_points()
        self._travel_m = 0.0
        self._last_s: float | None = None
        self.phase = Phase.CLEAR
        self.profile = DepthProfile(np.full(int(round(2 * SPAN_M / BIN_M)), np.inf))
        self.beside = self.profile
        self.ahead_m = math.inf
        self.looming_s = math.inf
        self._side = 0  # re-measuring toward (+1 right, -1 left)
        self._offset_m = 0.0  # sidestepped since it was held (signed, + right)
        self.off_track_m = 0.0  # sidestepped by this stage (evading, re-measuring), + right
        self._looming = Streak()
        self._moving = Streak()
        self._moving_side = Streak()
        self.moving_ahead = False
        self.moving_side = 0
        # (side, distance flown, time) where and when something last moved on one side
        self._moved_at: tuple[int, float, float] = (0, -math.inf, -math.inf)
        self._moved_s = -math.inf  # when something last moved (across or beside)
        self._careful_until_m = -math.inf
        self.retreated_m = 0.0  # backed away from what is coming, since it last was
        self._tried: set[int] = set()
        self._searched_m = 0.0  # the farthest the held search got from where it was held
        self._reapproached = False  # backed off to look again since the way was last clear
        # backing off to look again: from this (travel, time)
        self._back_from: tuple[float, float] | None = None

    # ------------------------------------------------------------------ the memory
    def observe(
        self,
        rf: RegionFlow | None,
        timestamp_s: float,
        height_m: float | None,
        commanded_m_s: tuple[float, float],
    ) -> None:
        """Move the remembered points by the vehicle's motion since the last frame (the
        measured velocity when the frame has it, else the last command), forget old ones, add
        this frame's within the height band, and rebuild the profile."""
        cfg = self.cfg
        ahead = rf.ahead if rf is not None else None
        dt = 0.0 if self._last_s is None else max(0.0, timestamp_s - self._last_s)
        self._last_s = timestamp_s
        if ahead is not None:
            fwd, right = ahead.velocity.forward_m_s, ahead.velocity.right_m_s
        else:
            fwd, right = commanded_m_s
        if dt > 0.0 and self.phase in (Phase.EVADING, Phase.REMEASURING, Phase.RETURNING):
            self.off_track_m += right * dt
        if dt > 0.0:
            self._travel_m += math.hypot(fwd, right) * dt
            if fwd < 0.0:
                self.retreated_m -= fwd * dt
        if dt > 0.0 and self._z.size:
            self._x = self._x - np.float32(right * dt)
            self._z = self._z - np.float32(fwd * dt)
            # points are forgotten by the distance flown since they were seen (a held vehicle
            # measures nothing new, and what it saw is still there), or after MEMORY_MAX_S
            fresh = self._travel_m - self._seen_at_m <= cfg.memory_m
            leaving = (self._z < BESIDE_KEEP_M) & (np.abs(self._x) > cfg.path_half_width_m)
            keep = (fresh | leaving) & (self._z > -0.5)
            keep &= timestamp_s - self._t <= MEMORY_MAX_S
            self._x, self._z, self._t = self._x[keep], self._z[keep], self._t[keep]
            self._sz = self._sz[keep]
            self._seen_at_m = self._seen_at_m[keep]
        self.looming_s = math.inf
        if ahead is not None and ahead.count:
            x, z, sz = surface_points(ahead, height_m, self.cfg)
            self._sz = np.concatenate([self._sz, sz])[-MAX_POINTS:]
            self._x = np.concatenate([self._x, x])[-MAX_POINTS:]
            self._z = np.concatenate([self._z, z])[-MAX_POINTS:]
            self._t = np.concatenate([self._t, np.full(z.size, timestamp_s)])[-MAX_POINTS:]
            self._seen_at_m = np.concatenate([self._seen_at_m, np.full(z.size, self._travel_m)])[
                -MAX_POINTS:
            ]
        self.moving_ahead = self._moving(ahead is not None and ahead.moving_ahead >= MOVING_SAMPLES)
        # which side something moves on: keep away from it
        side = 0
        if ahead is not None and ahead.moving_left + ahead.moving_right >= MOVING_SAMPLES:
            if ahead.moving_left >= 2 * ahead.moving_right:
                side = -1
            elif ahead.moving_right >= 2 * ahead.moving_left:
                side = 1
        self.moving_side = side if self._moving_side(side) else 0
        if self.moving_side:
            self._moved_at = (self.moving_side, self._travel_m, timestamp_s)
        # slow or held, a static-world depth cannot see an obstacle coming head-on; its
        # looming can
        looming = (
            ahead is not None
            and fwd < LOOMING_MAX_FORWARD_M_S
            and ahead.looming_s < cfg.looming_evade_s
        )
        if self._looming(looming):
            self.looming_s = ahead.looming_s
        if self.moving_ahead or self.moving_side:
            self._moved_s = timestamp_s
        elif (
            self.phase is Phase.BLOCKED
            and MOVED_QUIET_S <= timestamp_s - self._moved_s <= MOVED_RECENT_S
        ):
            # boxed in by something that moved (an obstacle coming past): its points were
            # placed by a static-world depth and are wrong; forget them, measure again
            self._forget()
        front = (self._z >= MIN_AHEAD_M) & (self._sz <= CREDIBLE * self._z)
        self.profile = DepthProfile.of(self._x[front], self._z[front])
        # beside the path the same rule, against at least the distance at which something
        # beside closes a side: what passes beside is kept as it leaves the view, while a far,
        # noisy measurement carried close is not a surface beside
        beside = self._sz <= CREDIBLE * np.maximum(self._z, np.float32(SIDE_SAFE_M))
        self.beside = DepthProfile.of(self._x[beside], self._z[beside])
        self.ahead_m = self.profile.path(0.0, cfg.path_half_width_m)

    def _clear_points(self) -> None:
        self._x = np.empty(0, np.float32)
        self._z = np.empty(0, np.float32)
        self._sz = np.empty(0, np.float32)
        self._t = np.empty(0, np.float64)
        self._seen_at_m = np.empty(0, np.float64)

    def _forget(self) -> None:
        self._clear_points()
        self._moved_s = -math.inf
        self.phase, self._tried, self._side, self._offset_m = Phase.CLEAR, set(), 0, 0.0
        self._careful_until_m = self._travel_m + CAREFUL_M  # nothing known ahead: creep

    @property
    def point_count(self) -> int:
        """Surface points remembered (the per-frame cost grows with them)."""
        return int(self._z.size)

    # ------------------------------------------------------------------ the command
    @property
    def coming(self) -> bool:
        """Something looms: coming at the vehicle."""
        return self.looming_s <= self.cfg.looming_evade_s

    def cap_m_s(self) -> float:
        """The highest forward speed from which reacting and then braking still stops at the
        stop distance."""
        cfg = self.cfg
        careful = cfg.remeasure_speed_m_s if self._travel_m < self._careful_until_m else math.inf
        margin = self.ahead_m - cfg.stop_distance_m
        if math.isinf(margin):
            return careful
        if margin <= 0.0:
            return 0.0
        bt = cfg.braking_m_s2 * cfg.reaction_time_s
        cap = -bt + math.sqrt(bt * bt + 2.0 * cfg.braking_m_s2 * margin)
        return 0.0 if cap < CREEP_M_S else min(cap, careful)

    def _open_side(self, rf: RegionFlow | None) -> int:
        """+1 right, -1 left: the side whose nearest surface beside the path is farther (the
        profile), else whose region flow is lower (the paper's nearness)."""
        hw = self.cfg.path_half_width_m
        right = self.profile.band(hw, hw + 1.5)
        left = self.profile.band(-hw - 1.5, -hw)
        if right != left:
            return 1 if right > left else -1
        if rf is not None and rf.right.scaled != rf.left.scaled:
            return 1 if rf.right.scaled < rf.left.scaled else -1
        return 1

    def shape(
        self,
        forward_m_s: float,
        right_m_s: float,
        guard: Guard,
        rf: RegionFlow | None,
        dt_s: float,
        course: Course | None = None,
    ) -> tuple[float, float, Guard]:
        """The fuzzy model's command after the frontal stage, and the guard that explains it.
        ``course``: a mission's leg; the way clear, the vehicle is pulled back to its line
        (instead of to the track this stage stepped off)."""
        cfg = self.cfg
        in_path = self.ahead_m <= cfg.evade_distance_m
        coming = self.coming
        threat = in_path or coming
        cap = self.cap_m_s()
        away = self._away_from_moving(right_m_s, guard)
        if self.moving_ahead and not coming:
            # something moves across the way at a depth the static model cannot give: stop
            # (hold the way it is clear of) until it has gone, stepping away from its side
            self.phase = Phase.BRAKING
            return 0.0, away, self._braking(guard)
        if away != right_m_s and not in_path:
            self.phase = Phase.EVADING
            g = Guard.EVADING_AHEAD if guard is Guard.NORMAL else guard
            return min(forward_m_s, cap), away, g
        if not threat:
            self.retreated_m = 0.0
        if self._back_from is not None:
            back_m = min(REAPPROACH_M, cfg.retreat_max_m)
            from_m, from_s = self._back_from
            # as far as it measures having moved, or as long as that takes (held by wind)
            if (
                self._travel_m - from_m < back_m
                and (self._last_s or 0.0) - from_s < 2.0 * back_m / cfg.retreat_speed_m_s
            ):
                self.phase = Phase.RETREATING
                return -cfg.retreat_speed_m_s, 0.0, Guard.RETREATING
            # backed off: approach again, measuring what is ahead anew on the way
            self._back_from, self._tried, self._side = None, set(), 0
            self.phase = Phase.CLEAR
        if not threat and math.isinf(cap):
            self._tried, self._side, self._offset_m = set(), 0, 0.0
            self._reapproached = False
            return forward_m_s, self._keep_off_sides(self._return(right_m_s, guard, course)), guard
        forward = min(forward_m_s, cap)
        if threat:
            prefer = self._side or self._open_side(rf)
            # never sidestep toward a side the camera cannot see, unless something is coming
            # at the vehicle: then being hit is the surer harm
            closed = (
                frozenset() if coming else frozenset(d for d in (1, -1) if guard.blind_toward(d))
            )
            held = forward <= CREEP_M_S
            way = SIDE_HELD_M if held else SIDE_SAFE_M
            if held and not coming:
                closed = closed | frozenset(self._tried)  # searched that way already
            shift = self.profile.gap(cfg, prefer, self.beside, closed, way)
            if shift is not None and abs(shift) >= BIN_M / 2:
                self.phase = Phase.EVADING
                speed = min(cfg.evade_speed_m_s, max(cfg.remeasure_speed_m_s, 1.2 * abs(shift)))
                d = 1 if shift > 0 else -1
                if held:
                    # sliding along what it is held short of toward a way that reads clear
                    # (often only unseen: beyond the view's edge at the stop distance): part
                    # of the search, at most remeasure_max_m that way; slowly where
                    # something is near beside
                    if self.beside.side_closed(d, cfg.path_half_width_m, SIDE_SAFE_M):
                        speed = min(speed, cfg.remeasure_speed_m_s)
                    if self._side == 0:  # a new search (a moving evade leaves its side, 0 m)
                        self._offset_m, self._searched_m = 0.0, 0.0
                    self._side = d
                    self._step_search(d * speed, dt_s)
                    if d * self._offset_m >= cfg.remeasure_max_m:
                        self._tried.add(d)
                    g = Guard.EVADING_AHEAD if guard is Guard.NORMAL else guard
                    return self._keep_distance(), d * speed, g
                # held short later, it re-measures on the way it was going, not back
                self._side, self._offset_m = d, 0.0
                right = math.copysign(speed, shift)
                return forward, right, Guard.EVADING_AHEAD if guard is Guard.NORMAL else guard
            if shift is not None:  # the path itself reads clear: only looming remains
                self.phase = Phase.BRAKING
                return forward, self._keep_off_sides(right_m_s), self._braking(guard)
            if coming:
                return self._escape(prefer)
            if cap <= 0.0 or self.phase in (Phase.REMEASURING, Phase.BLOCKED):
                right = self._remeasure(rf, dt_s)
                blind = guard.blind_toward(right) and not coming
                keep = self._keep_distance() if right and not blind else 0.0
                return keep, 0.0 if blind else right, self._held_guard(guard)
        braking = forward < forward_m_s
        self.phase = Phase.BRAKING if braking else Phase.CLEAR
        if not threat and course is not None:
            # something farther ahead than the evade distance: a mission's pull-back goes on
            right_m_s = self._return(right_m_s, guard, course)
            if braking:
                self.phase = Phase.BRAKING
        return forward, self._keep_off_sides(right_m_s), self._braking(guard) if braking else guard

    def _escape(self, prefer: int) -> tuple[float, float, Guard]:
        """Something coming at the vehicle and no clear way known: step aside at the evade
        speed toward a side not closed beside it (first away from where the nearest of it
        lies, else ``prefer``; held or blocked alike, blind or not: being hit is the surer
        harm); with both closed, back away along the way it came (flown a moment ago, so
        free), at most ``retreat_max_m``."""
        cfg = self.cfg
        away = self.profile.away_from_nearest(cfg.path_half_width_m + 0.5)
        prefer = away or prefer
        for d in (prefer, -prefer):
            speed = self._held_side_speed(d, cfg.evade_speed_m_s)
            if speed > 0.0:
                self.phase, self._side = Phase.REMEASURING, d
                return 0.0, d * speed, Guard.EVADING_AHEAD
        if self.retreated_m < cfg.retreat_max_m:
            self.phase = Phase.RETREATING
            return -cfg.retreat_speed_m_s, 0.0, Guard.RETREATING
        self.phase = Phase.BLOCKED
        return 0.0, 0.0, Guard.BLOCKED_AHEAD

    def _away_from_moving(self, right_m_s: float, guard: Guard) -> float:
        """Something moving on one side (a sliding wall, a door): sidestep away from it at
        the evade speed, unless that way is closed or blind."""
        d = -self.moving_side
        if d == 0 or guard.blind_toward(d):
            return right_m_s
        if self.beside.side_closed(d, self.cfg.path_half_width_m):
            return right_m_s
        return d * max(abs(right_m_s) if right_m_s * d > 0 else 0.0, self.cfg.evade_speed_m_s)

    def _return(self, right_m_s: float, guard: Guard, course: Course | None = None) -> float:
        """The way clear, come back toward the track this stage stepped off (a lane change
        undone), or to a mission leg's line, at ``return_speed_m_s`` at most (and 1 m/s per
        metre off it), when the way back is clear as well: nothing ahead on it, nothing
        beside on the way there, the camera seeing that side, and nothing moved there lately."""
        cfg = self.cfg
        back = -self.off_track_m if course is None else -course.offset_right_m
        if abs(back) < RETURN_DEADBAND_M or cfg.return_speed_m_s <= 0.0 or guard.blind_toward(back):
            self.phase = Phase.CLEAR
            return right_m_s
        step = math.copysign(min(cfg.return_speed_m_s, abs(back)), back)
        shift = math.copysign(min(abs(back), 1.0), back)
        side, moved_at_m, _ = self._moved_at
        hw = cfg.path_half_width_m
        if (
            self.profile.path(shift, hw) <= cfg.evade_distance_m
            or self.beside.band(min(0.0, shift) - hw, max(0.0, shift) + hw) <= SIDE_SAFE_M
            or (side * back > 0 and self._travel_m - moved_at_m <= MOVED_KEEP_M)
        ):
            self.phase = Phase.CLEAR
            return right_m_s
        self.phase = Phase.RETURNING
        return right_m_s + step

    def _braking(self, guard: Guard) -> Guard:
        return Guard.BRAKING_AHEAD if guard is Guard.NORMAL else guard

    def _held_guard(self, guard: Guard) -> Guard:
        if guard is not Guard.NORMAL:
            return guard
        return Guard.BLOCKED_AHEAD if self.phase is Phase.BLOCKED else Guard.REMEASURING

    def _keep_off_sides(self, right_m_s: float) -> float:
        """Never sidestep into a surface just beside the swept band."""
        d = 1 if right_m_s > 0 else -1
        if right_m_s != 0.0 and self.beside.side_closed(d, self.cfg.path_half_width_m):
            return 0.0
        return right_m_s

    def _remeasure(self, rf: RegionFlow | None, dt_s: float) -> float:
        """Held short: sidestep slowly toward the open side, at most ``remeasure_max_m`` each
        way from where it stopped; then the other side; then blocked."""
        cfg = self.cfg
        if self.phase is Phase.BLOCKED:
            return 0.0  # boxed in: held until the pilot or a mission takes over
        if self._side == 0:
            self._side = self._open_side(rf)
            self._offset_m = 0.0
            if not self._tried:
                self._searched_m = 0.0
        moved, _, moved_s = self._moved_at
        if (
            moved
            and self._side == moved
            and self._last_s - moved_s <= MOVED_RECENT_S
            and -moved not in self._tried
        ):
            self._side, self._offset_m = -moved, 0.0  # not toward what moves there
        self.phase = Phase.REMEASURING
        # something coming closer (looming): get out of its way at the evade speed
        fast = cfg.evade_speed_m_s if self.coming else cfg.remeasure_speed_m_s
        speed = self._held_side_speed(self._side, fast)
        exhausted = self._side * self._offset_m >= cfg.remeasure_max_m
        if exhausted or speed <= 0.0:
            self._tried.add(self._side)
            if -self._side in self._tried:
                if (
                    not self._reapproached
                    and cfg.retreat_max_m > 0.0
                    and self._searched_m < REAPPROACH_STILL_M
                ):
                    # boxed in where it stopped (a narrow place): what it measured on the way
                    # in may be wrong (a narrow corridor's walls mis-tracked into the path);
                    # back off along the way it came and approach again, once
                    self._reapproached = True
                    self._back_from = (self._travel_m, self._last_s or 0.0)
                    self.phase = Phase.RETREATING
                    return 0.0
                self.phase = Phase.BLOCKED
                return 0.0
            self._side = -self._side
            speed = self._held_side_speed(self._side, fast)
        self._step_search(self._side * speed, dt_s)
        return self._side * speed

    def _step_search(self, right_m_s: float, dt_s: float) -> None:
        """The held search's bookkeeping: where it is from where it was held (+ right), and
        the farthest it has been (a search that could not move at all backs off instead)."""
        self._offset_m += right_m_s * dt_s
        self._searched_m = max(self._searched_m, abs(self._offset_m))

    def _keep_distance(self) -> float:
        """Held and sliding: the forward speed (<= 0) that eases back to the stop distance
        from what is ahead when it has come nearer (a wall slanting toward the way it slides,
        a drift), so what it slides along stays where the sides are judged from."""
        cfg = self.cfg
        short = cfg.stop_distance_m - KEEP_MARGIN_M - self.ahead_m
        return -min(KEEP_BACK_M_S, short) if short > 0.0 and cfg.retreat_max_m > 0.0 else 0.0

    def _held_side_speed(self, direction: int, fast_m_s: float) -> float:
        """How fast a held vehicle may sidestep toward ``direction``: 0 where something is
        nearer than ``SIDE_HELD_M`` just beside the swept band (closed), the re-measure speed
        where something is nearer than ``SIDE_SAFE_M`` (it stops within what it can see, a
        wall beside entering the view at its edge), else ``fast_m_s``."""
        hw = self.cfg.path_half_width_m
        if self.beside.side_closed(direction, hw, SIDE_HELD_M):
            return 0.0
        if self.beside.side_closed(direction, hw, SIDE_SAFE_M):
            return min(fast_m_s, self.cfg.remeasure_speed_m_s)
        return fast_m_s
