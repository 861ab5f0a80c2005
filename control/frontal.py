"""The frontal stage: never fly into what is ahead (beesight's addition to the paper, whose
fuzzy models have no rule for a surface at the focus of expansion).

It keeps the surface points measured ahead (:mod:`vision.ahead`), moved with the vehicle, as
a depth profile, and after the fuzzy model it brakes short of the path's nearest surface,
evades toward a clear offset, re-measures by parallax while held, steps aside from (or backs
away from) what comes at it, and waits for what crosses. Each move is bounded by the obstacle
map (:mod:`control.map_check`). Stateful, I/O-free; the heading is held throughout. The
rules and their settings: the docs' "Control, the frontal stage and the map" page."""

from __future__ import annotations

import math

import numpy as np

from beesight.control.config import FrontalConfig
from beesight.control.depth_profile import (
    BIN_M,
    SIDE_HELD_M,
    SIDE_SAFE_M,
    SPAN_M,
    DepthProfile,
    surface_points,
)
from beesight.control.held_search import MOVED_RECENT_S, HeldSearch
from beesight.control.map_check import MapCheck
from beesight.control.shaping import Streak, stopping_speed_m_s
from beesight.control.surface_memory import SurfaceMemory
from beesight.control.types import Course, Guard, Phase, Pose
from beesight.vision.types import RegionFlow

CREEP_M_S = 0.05  # a braking cap below this is a stop
MOVING_SAMPLES = 5  # samples moving across the image centre, two frames running: hold
LOOMING_MAX_FORWARD_M_S = 0.3  # looming is watched below this forward speed
RETURN_DEADBAND_M = 0.15
MOVED_QUIET_S = 2.0  # blocked by something that moved: once nothing has moved for this long
# (and it moved within MOVED_RECENT_S), what is remembered is not trusted: start over
MOVED_KEEP_M = 3.0  # no return toward a side where something moved within this much flight
CAREFUL_M = 1.0  # after forgetting, this far at the re-measure speed: nothing is known ahead


class FrontalStage:
    """See the module docstring. ``observe`` each frame, then ``shape`` the command."""

    def __init__(self, cfg: FrontalConfig) -> None:
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        self.memory = SurfaceMemory()
        self._travel_m = 0.0
        self._last_s: float | None = None
        self.phase = Phase.CLEAR
        self.profile = DepthProfile(np.full(int(round(2 * SPAN_M / BIN_M)), np.inf))
        self.beside = self.profile
        self.ahead_m = math.inf
        self.looming_s = math.inf
        self.check = MapCheck(self.cfg)
        self.search = HeldSearch(self.cfg, self.check.lateral_m_s)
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

    # ------------------------------------------------------------------ the memory
    def observe(
        self,
        rf: RegionFlow | None,
        timestamp_s: float,
        height_m: float | None,
        commanded_m_s: tuple[float, float],
        pose: Pose | None = None,
    ) -> None:
        """Move the remembered points by the vehicle's motion since the last frame (the
        measured velocity when the frame has it, else the last command), forget old ones, add
        this frame's within the height band, and rebuild the profile; then the map, at
        ``pose`` (None: dead-reckoned)."""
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
        if dt > 0.0:
            hw = cfg.path_half_width_m
            self.memory.move(fwd * dt, right * dt, self._travel_m, timestamp_s, cfg.memory_m, hw)
        self.looming_s = math.inf
        surface = None
        if ahead is not None and ahead.count:
            surface = surface_points(ahead, height_m, self.cfg)
            self.memory.add(*surface, timestamp_s, self._travel_m)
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
        moved = (fwd * dt, right * dt)
        self.check.observe(pose, moved, timestamp_s, ahead, surface, height_m, self.moving_ahead)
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
        self.profile, self.beside = self.memory.profiles()
        self.ahead_m = self.profile.path(0.0, cfg.path_half_width_m)

    def _forget(self) -> None:
        self.memory.clear()
        self._moved_s = -math.inf
        self.phase = Phase.CLEAR
        self.search.forget()
        self._careful_until_m = self._travel_m + CAREFUL_M  # nothing known ahead: creep

    @property
    def point_count(self) -> int:
        """Surface points remembered (the per-frame cost grows with them)."""
        return self.memory.count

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
        cap = stopping_speed_m_s(margin, cfg.braking_m_s2, cfg.reaction_time_s)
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
        """The fuzzy model's command after the frontal stage, and the guard that explains it,
        bounded by the map (control.map_check). ``course``: a mission's leg; the way clear,
        the vehicle is pulled back to its line (instead of to the track this stage stepped
        off)."""
        forward, right, guard = self._shape(forward_m_s, right_m_s, guard, rf, dt_s, course)
        return self.check.bound(forward, right, guard, self.coming)

    def _shape(self, forward_m_s, right_m_s, guard, rf, dt_s, course):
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
        if not threat:  # the way clear (whatever is farther): a later hold searches anew
            self.retreated_m = 0.0
            self.search.clear()
        backing = self.search.backing(self._travel_m, self._last_s or 0.0)
        if backing:
            self.phase = Phase.RETREATING
            return -cfg.retreat_speed_m_s, 0.0, Guard.RETREATING
        if backing is False:  # backed off: approach again, measuring what is ahead anew
            self.phase = Phase.CLEAR
        if not threat and math.isinf(cap):
            self.search.side = 0
            return forward_m_s, self._keep_off_sides(self._return(right_m_s, guard, course)), guard
        forward = min(forward_m_s, cap)
        if threat:
            prefer = self.search.side or self._open_side(rf)
            # never sidestep toward a side the camera cannot see, unless something is coming
            # at the vehicle: then being hit is the surer harm
            closed = (
                frozenset() if coming else frozenset(d for d in (1, -1) if guard.blind_toward(d))
            ) | frozenset(d for d in (1, -1) if self.check.side_closed(d, coming))
            held = forward <= CREEP_M_S
            way = SIDE_HELD_M if held else SIDE_SAFE_M
            if held and not coming:
                closed = closed | frozenset(self.search.tried)  # searched that way already
            shift = None
            going = self.search.side if self.phase is Phase.EVADING else 0
            if going and going not in closed:
                # evading one way, it keeps to it while a way is there (switching to whichever
                # gap is a bin nearer, or to the other side whenever one frame's view of a
                # side is poor, dithered in front of something coming head-on)
                shift = self.profile.gap(cfg, going, self.beside, closed | {-going}, way)
            if shift is None:
                shift = self.profile.gap(cfg, prefer, self.beside, closed, way)
            if shift is not None and abs(shift) >= BIN_M / 2:
                return self._evade(shift, held, forward, guard, dt_s)
            if shift is not None:  # the path itself reads clear: only looming remains
                self.phase = Phase.BRAKING
                return forward, self._keep_off_sides(right_m_s), self._braking(guard)
            if coming:
                return self._escape(prefer)
            if cap <= 0.0 or self.phase in (Phase.REMEASURING, Phase.BLOCKED):
                right = self._remeasure(prefer, dt_s)
                blind = guard.blind_toward(right) and not coming
                held_right = right and not blind
                keep = self.search.keep_distance_m_s(self.ahead_m, dt_s) if held_right else 0.0
                return keep, 0.0 if blind else right, self._held_guard(guard)
        braking = forward < forward_m_s
        self.phase = Phase.BRAKING if braking else Phase.CLEAR
        if not threat and course is not None:
            # something farther ahead than the evade distance: a mission's pull-back goes on
            right_m_s = self._return(right_m_s, guard, course)
            if braking:
                self.phase = Phase.BRAKING
        return forward, self._keep_off_sides(right_m_s), self._braking(guard) if braking else guard

    def _evade(self, shift: float, held: bool, forward: float, guard: Guard, dt_s: float):
        """Sidestep toward the gap ``shift`` (m) away: while held short, sliding along what
        it is held short of (part of the search); else stepping off the track for good."""
        cfg = self.cfg
        self.phase = Phase.EVADING
        speed = min(cfg.evade_speed_m_s, max(cfg.remeasure_speed_m_s, 1.2 * abs(shift)))
        d = 1 if shift > 0 else -1
        speed = min(speed, self.check.lateral_m_s(d, self.coming))
        g = Guard.EVADING_AHEAD if guard is Guard.NORMAL else guard
        if held:
            if self.beside.side_closed(d, cfg.path_half_width_m, SIDE_SAFE_M):
                speed = min(speed, cfg.remeasure_speed_m_s)  # something near beside
            self.search.slide(d, speed, dt_s)
            return self.search.keep_distance_m_s(self.ahead_m, dt_s), d * speed, g
        # held short later, it re-measures on the way it was going, not back
        self.search.side, self.search.offset_m = d, 0.0
        return forward, math.copysign(speed, shift), g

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
            speed = self.search.side_speed(self.beside, d, cfg.evade_speed_m_s, coming=True)
            if speed > 0.0:
                self.phase, self.search.side = Phase.REMEASURING, d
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

    def _remeasure(self, prefer: int, dt_s: float) -> float:
        """Held short: the search's sidestep (control.held_search), toward ``prefer`` when it
        starts; boxed in, it stays held until the pilot or a mission takes over."""
        if self.phase is Phase.BLOCKED:
            return 0.0
        right, self.phase = self.search.remeasure(
            prefer,
            self.beside,
            self.coming,
            self._moved_at,
            self._travel_m,
            self._last_s or 0.0,
            dt_s,
        )
        return right
