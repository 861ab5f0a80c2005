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
    SPAN_M,
    DepthProfile,
    surface_points,
)
from beesight.control.frontal_decision import LOOMING_CREEP_M_S, FrontalDecision
from beesight.control.held_search import MOVED_RECENT_S, HeldSearch
from beesight.control.map_check import MapCheck
from beesight.control.shaping import Evidence, MedianRate, Streak
from beesight.control.surface_memory import SurfaceMemory
from beesight.control.types import FrontalEvidence, Phase, Pose
from beesight.vision.types import RegionFlow

MOVING_SAMPLES = 5  # samples moving across the image centre, two frames running: hold
INWARD_SAMPLES = 4  # samples beside moving toward the path, summed over frames: a mover (2 a
# frame add up, at 0.6 kept a frame: a person a few metres off covers one grid column)
LOOMING_MAX_FORWARD_M_S = 0.3  # looming is watched below this forward speed
assert LOOMING_CREEP_M_S < LOOMING_MAX_FORWARD_M_S  # what looms is approached still watched
MOVED_QUIET_S = 2.0  # blocked by something that moved: once nothing has moved for this long
# (and it moved within MOVED_RECENT_S), what is remembered is not trusted: start over
CAREFUL_M = 1.0  # after forgetting, this far at the re-measure speed: nothing is known ahead


class FrontalStage(FrontalDecision):
    """See the module docstring. ``observe`` each frame, then ``shape`` the command
    (:class:`~beesight.control.frontal_decision.FrontalDecision`)."""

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
        self._looming = MedianRate()
        self._moving = Streak()
        self._moving_side = Streak()
        self._inward = Evidence(INWARD_SAMPLES)
        self.moving_inward = False  # something beside walks toward the path (samples add up)
        self.moving_ahead = False
        self.moving_side = 0
        # (side, distance flown, time) where and when something last moved on one side
        self._moved_at: tuple[int, float, float] = (0, -math.inf, -math.inf)
        self._moved_s = -math.inf  # when something last moved (across or beside)
        self._careful_until_m = -math.inf
        self.retreated_m = 0.0  # backed away from what is coming, since it last was
        self._escape_step = (0, -math.inf)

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
        self.moving_inward = self._inward(ahead.moving_inward if ahead is not None else 0)
        if self.moving_side:
            self._moved_at = (self.moving_side, self._travel_m, timestamp_s)
        moved = (fwd * dt, right * dt)
        self.check.observe(
            pose,
            moved,
            timestamp_s,
            ahead,
            surface,
            height_m,
            self.moving_ahead,
            self.moving_inward,
        )
        # slow or held, a static-world depth cannot see an obstacle coming head-on; its
        # looming can (faster, the vehicle's own approach expands the view)
        watched = ahead is not None and fwd < LOOMING_MAX_FORWARD_M_S
        self.looming_s = self._looming(ahead.looming_s if watched else math.inf)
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

    def evidence(self) -> FrontalEvidence:
        """This frame's inputs to the decision, for the per-frame log."""
        c = self.check.clear
        return FrontalEvidence(
            ahead_m=self.ahead_m,
            looming_s=self.looming_s,
            moving_ahead=int(self.moving_ahead),
            moving_side=self.moving_side,
            moving_inward=int(self.moving_inward),
            map_forward_m=c.forward_m,
            map_left_m=c.left_m,
            map_right_m=c.right_m,
        )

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
