"""Stepping aside from what comes at the vehicle (the frontal stage's escape,
control.frontal_decision): sideways at the evade speed toward a side not closed, and back at
the retreat speed while the retreat allows; with both sides closed, back away only."""

from __future__ import annotations

import math

from beesight.control.config import FrontalConfig
from beesight.control.depth_profile import DepthProfile
from beesight.control.held_search import HeldSearch
from beesight.control.map_check import MapCheck
from beesight.control.types import Guard, Phase

ESCAPE_MARGIN_M = 0.3  # an escape's step clears the swept band by this much

Command = tuple[float, float, Guard]  # forward m/s, right m/s, and the guard that explains it


def _step_m(cfg: FrontalConfig) -> float:
    """How far an escape's step goes sideways: the swept band, cleared by the margin."""
    return 2.0 * cfg.path_half_width_m + ESCAPE_MARGIN_M


class Escape:
    """The escape half of :class:`~beesight.control.frontal_decision.FrontalDecision`."""

    cfg: FrontalConfig
    phase: Phase
    profile: DepthProfile
    beside: DepthProfile
    check: MapCheck
    search: HeldSearch
    retreated_m: float
    _last_s: float | None
    _escape_step: tuple[int, float]  # stepping aside from what came: (side, until, s)

    def _escaping(self, s: object) -> Command | None:
        """Stepping aside from something that came at the vehicle: the step goes on for the
        time it takes to clear the swept band at that speed (``_escape``), the side still
        open, though the looming that started it drops out for a frame (else it dithers in
        front of what comes)."""
        side, until_s = self._escape_step
        if not side or (self._last_s or 0.0) >= until_s:
            return None
        speed = self._escape_speed(side)
        if speed <= 0.0:
            self._escape_step = (0, -math.inf)
            return None
        return self._step(side, speed)

    def _escape(self, prefer: int, avoid: frozenset[int] = frozenset()) -> Command:
        """Something coming at the vehicle and no clear way known: step aside at the evade
        speed toward a side not closed beside it (first away from where the nearest of it
        lies, else ``prefer``; held or blocked alike, blind or not: being hit is the surer
        harm), never into ``avoid`` nor toward where the nearest of it lies; with no side
        left, back away along the way it came (flown a moment ago, so free), at most
        ``retreat_max_m``."""
        cfg = self.cfg
        away = self.profile.away_from_nearest(cfg.path_half_width_m + 0.5)
        if away:
            # never toward it: with the side away from it closed or blind, back away instead
            # (`head_on`'s crate passing on the left, the right of open ground blind: it
            # stepped left into the crate; a cart passing a vehicle that had stepped clear
            # of it, the wall beside: it stepped back into the cart's way)
            avoid = avoid | {-away}
        prefer = away or prefer
        for d in (prefer, -prefer):
            if d in avoid:
                continue
            speed = self._escape_speed(d)
            if speed > 0.0:
                clear_s = _step_m(cfg) / speed
                self._escape_step = (d, (self._last_s or 0.0) + clear_s)
                return self._step(d, speed)
        if self.retreated_m < cfg.retreat_max_m:
            self.phase = Phase.RETREATING
            return -cfg.retreat_speed_m_s, 0.0, Guard.RETREATING
        self.phase = Phase.BLOCKED
        return 0.0, 0.0, Guard.BLOCKED_AHEAD

    def _step(self, side: int, speed: float) -> Command:
        """One frame of an escape's step: sideways at ``speed``, and back as well, at the
        retreat speed while the retreat allows (the way it came, flown a moment ago): what
        comes takes longer to arrive, and a vehicle held short of something beside the way
        (a door sliding across ahead of it) steps clear of its track instead of along its
        face."""
        cfg = self.cfg
        self.phase, self.search.side = Phase.REMEASURING, side
        back = -cfg.retreat_speed_m_s if self.retreated_m < cfg.retreat_max_m else 0.0
        return back, side * speed, Guard.EVADING_AHEAD

    def _escape_speed(self, direction: int) -> float:
        """How fast to step aside from something coming: the held search's side speed (the
        memory's points beside, the map), or, where only the memory closes that side and the
        map has seen the whole step clear, the map's (a door sliding back reads as a near
        surface beside it: `dynamic`'s phantoms held a vehicle in a crate's way with the map
        seeing 1.7 m free; the map does not keep what a mover's motion misplaces)."""
        cfg = self.cfg
        speed = self.search.side_speed(self.beside, direction, cfg.evade_speed_m_s, coming=True)
        if speed > 0.0 or self.check.seen_clear_m(direction) < _step_m(cfg):
            return speed
        return min(cfg.evade_speed_m_s, self.check.lateral_m_s(direction, coming=True))
