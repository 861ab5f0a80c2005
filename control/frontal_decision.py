"""The frontal stage's decision (:class:`FrontalDecision`): after the fuzzy model, the
first rule of ``RULES`` that applies gives the command and the :class:`~control.types.Phase`
it leaves the stage in; none applies: cruise under the speed cap. The phases: CLEAR (the
fuzzy command), BRAKING (short of what is ahead, or for a mover across), EVADING (toward a
gap), REMEASURING and BLOCKED (held: the search, control.held_search), RETREATING (backing
off), RETURNING (back to the track or the leg's line). What it decides from is the stage's
memory (control.frontal)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from beesight.control.config import FrontalConfig
from beesight.control.depth_profile import BIN_M, SIDE_HELD_M, SIDE_SAFE_M, DepthProfile
from beesight.control.escape import Command, Escape
from beesight.control.held_search import HeldSearch
from beesight.control.map_check import MapCheck
from beesight.control.shaping import stopping_speed_m_s
from beesight.control.types import Course, Guard, Phase
from beesight.vision.types import RegionFlow

CREEP_M_S = 0.05  # a braking cap below this is a stop
RETURN_DEADBAND_M = 0.15
LOOMING_WATCH = 2.0  # something looming within this many times the evade time ...
LOOMING_CREEP_M_S = 0.2  # ... is approached no faster (below control.frontal's watch speed)
MOVED_KEEP_M = 3.0  # no return toward a side where something moved within this much flight


@dataclass(slots=True)
class _Situation:
    """One frame's inputs to the decision and what follows from them: ``in_path``, something
    within the evade distance in the swept path; ``coming``, something looms; ``cap_m_s``,
    the forward speed that still stops short; ``away_m_s``, the sidestep away from a mover
    beside (else the fuzzy one)."""

    forward_m_s: float
    right_m_s: float
    guard: Guard
    rf: RegionFlow | None
    dt_s: float
    course: Course | None
    in_path: bool
    coming: bool
    threat: bool
    cap_m_s: float
    away_m_s: float


class FrontalDecision(Escape):
    """The command half of :class:`~beesight.control.frontal.FrontalStage`, which fills
    these from what it observes each frame."""

    cfg: FrontalConfig
    phase: Phase
    profile: DepthProfile
    beside: DepthProfile
    ahead_m: float
    looming_s: float
    check: MapCheck
    search: HeldSearch
    off_track_m: float
    moving_ahead: bool
    moving_side: int
    retreated_m: float
    _travel_m: float
    _last_s: float | None
    _careful_until_m: float
    _moved_at: tuple[int, float, float]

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
        if self.looming_s <= LOOMING_WATCH * cfg.looming_evade_s:
            # something comes, not near yet: no faster than looming is still watched at (the
            # depth ahead is stale while slow; flying on, the vehicle met `dynamic`'s crate)
            careful = min(careful, LOOMING_CREEP_M_S)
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
        """The decision: the first of the rules (``RULES``, in order) that applies gives the
        command and the phase it leaves the stage in; none applies: cruise."""
        cfg = self.cfg
        in_path = self.ahead_m <= cfg.evade_distance_m
        coming = self.coming
        s = _Situation(
            forward_m_s,
            right_m_s,
            guard,
            rf,
            dt_s,
            course,
            in_path=in_path,
            coming=coming,
            threat=in_path or coming,
            cap_m_s=self.cap_m_s(),
            away_m_s=self._away_from_moving(right_m_s, guard),
        )
        for rule in self.RULES:
            command = rule(self, s)
            if command is not None:
                return command
        return self._cruise(s)

    # ---- the rules, in order: each returns the command (forward, right, guard), or None
    def _mover_across(self, s: _Situation) -> Command | None:
        """Something moves across the way at a depth the static model cannot give: stop
        (hold the way it is clear of) until it has gone, stepping away from its side."""
        if not self.moving_ahead or s.coming:
            return None
        self.phase = Phase.BRAKING
        return 0.0, s.away_m_s, self._braking(s.guard)

    def _mover_beside(self, s: _Situation) -> Command | None:
        """Something moves on one side and nothing is in the path: step away from it."""
        if s.away_m_s == s.right_m_s or s.in_path:
            return None
        self.phase = Phase.EVADING
        g = Guard.EVADING_AHEAD if s.guard is Guard.NORMAL else s.guard
        return min(s.forward_m_s, s.cap_m_s), s.away_m_s, g

    def _backing_off(self, s: _Situation) -> Command | None:
        """The held search's retreat (control.held_search): back away while it asks; once
        backed off, approach again, measuring what is ahead anew. The way clear, a later
        hold searches anew. Something coming: not this rule (escaping it is)."""
        if not s.threat:
            self.retreated_m = 0.0
            self.search.clear()
        if s.coming:
            return None  # something coming: the escape decides (sideways first), not the search
        backing = self.search.backing(self._travel_m, self._last_s or 0.0)
        if backing:
            self.phase = Phase.RETREATING
            return -self.cfg.retreat_speed_m_s, 0.0, Guard.RETREATING
        if backing is False:
            self.phase = Phase.CLEAR
        return None

    def _way_clear(self, s: _Situation) -> Command | None:
        """Nothing in the path and no speed cap: the fuzzy command, pulled back to the track
        (or the leg's line) and kept off the sides."""
        if s.threat or not math.isinf(s.cap_m_s):
            return None
        self.search.side = 0
        right = self._keep_off_sides(self._return(s.right_m_s, s.guard, s.course))
        return s.forward_m_s, right, s.guard

    def _threatened(self, s: _Situation) -> Command | None:
        """Something in the path or coming: evade toward the nearest gap on a side that is
        open, seen (unless something is coming: then being hit is the surer harm) and not
        searched already; coming with the path reading clear, step aside toward a side it
        sees (else brake); coming with no gap, escape; held with no gap, the held search.
        None: brake as the cap says (cruise)."""
        if not s.threat:
            return None
        cfg = self.cfg
        forward = min(s.forward_m_s, s.cap_m_s)
        prefer = self.search.side or self._open_side(s.rf)
        closed = self._closed_sides(s.guard, s.coming)
        held = forward <= CREEP_M_S
        way = SIDE_HELD_M if held else SIDE_SAFE_M
        if held and not s.coming:
            closed = closed | frozenset(self.search.tried)  # searched that way already
        shift = None
        going = self.search.side if self.phase is Phase.EVADING else 0
        if going and going not in closed:
            # evading one way, it keeps to it while a way is there (switching to whichever
            # gap is a bin nearer, or to the other side whenever one frame's view of a side
            # is poor, dithered in front of something coming head-on)
            shift = self.profile.gap(cfg, going, self.beside, closed | {-going}, way)
        if shift is None:
            shift = self.profile.gap(cfg, prefer, self.beside, closed, way)
        if shift is not None and abs(shift) >= BIN_M / 2:
            return self._evade(shift, held, forward, s.guard, s.dt_s)
        if s.coming and (shift is not None or self.check.forward_m_s() <= CREEP_M_S):
            # something comes and the path reads clear (looming is watched only while slow,
            # when the depth ahead is measured no more: a crate coming at a hovering vehicle
            # stays where it was last measured), or it is held for a mover's lane
            # (control.map_check): braking does nothing; step aside toward a side it sees
            # (looming read from a frame it cannot see is noise)
            blind = frozenset(d for d in (1, -1) if s.guard.blind_toward(d))
            if len(blind) < 2:
                return self._escape(prefer, blind)
        if shift is not None:  # the path reads clear, both sides blind: brake
            self.phase = Phase.BRAKING
            return forward, self._keep_off_sides(s.right_m_s), self._braking(s.guard)
        if s.coming:
            return self._escape(prefer)
        if s.cap_m_s <= 0.0 or self.phase in (Phase.REMEASURING, Phase.BLOCKED):
            right = self._remeasure(prefer, s.dt_s)
            blind = s.guard.blind_toward(right) and not s.coming
            held_right = right and not blind
            keep = self.search.keep_distance_m_s(self.ahead_m, s.dt_s) if held_right else 0.0
            return keep, 0.0 if blind else right, self._held_guard(s.guard)
        return None

    RULES = (Escape._escaping, _mover_across, _mover_beside, _backing_off, _way_clear, _threatened)

    def _cruise(self, s: _Situation) -> Command:
        """No rule applied: the fuzzy command under the speed cap (braking below it); a
        mission's pull-back to its line goes on while what is ahead is farther than the evade
        distance."""
        forward = min(s.forward_m_s, s.cap_m_s)
        braking = forward < s.forward_m_s
        self.phase = Phase.BRAKING if braking else Phase.CLEAR
        right = s.right_m_s
        if not s.threat and s.course is not None:
            right = self._return(right, s.guard, s.course)
            if braking:
                self.phase = Phase.BRAKING
        guard = self._braking(s.guard) if braking else s.guard
        return forward, self._keep_off_sides(right), guard

    def _closed_sides(self, guard: Guard, coming: bool) -> frozenset[int]:
        """The sides (+1 right, -1 left) no sidestep may take: unseen by the camera (unless
        something is coming) or closed in the map."""
        blind = frozenset() if coming else frozenset(d for d in (1, -1) if guard.blind_toward(d))
        return blind | frozenset(d for d in (1, -1) if self.check.side_closed(d, coming))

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
