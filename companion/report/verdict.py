"""What happened in a run, in one line, and the moments worth a look (start, first evasion,
each hold, a failsafe, the pilot's mode change, the collision)."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from beesight.companion.report.data import RunData

HOLD_GUARDS = ("blocked_ahead",)
MAX_HOLDS = 4
EXIT_WHY = {
    "duration": "flew its set time",
    "condition": "the harness ended it (the goal, a collision or the mission's end)",
    "signal": "stopped by a signal (Ctrl-C or SIGTERM)",
    "camera_lost": "the camera was lost: handed over to the autopilot",
    "landed": "landed",
    "pilot_took_over": "the pilot took over (changed the mode)",
    "exception": "an error in the companion (see its log)",
}
STATE_WHY = {
    "engaged": "commanding",
    "no_frame_yet": "waiting for the first frame",
    "not_armed": "vehicle not armed",
    "not_engaged": "not in the mode the companion engaged",
    "pilot_took_over": "the pilot changed the mode",
    "camera_lost": "camera lost",
    "stale_frame": "frames too old",
    "link_lost": "autopilot heartbeat lost",
    "link_degraded": "telemetry link degraded",
    "handed_over": "handed over to the autopilot",
}


class Outcome(enum.Enum):
    REACHED = "reached the goal"
    MISSION = "mission complete"
    COLLIDED = "collided"
    HELD = "held"
    FAILSAFE = "stopped by a failsafe"
    TOOK_OVER = "pilot took over"
    ENDED = "ended"


COLOURS = {
    Outcome.REACHED: "#1b7f3b",
    Outcome.MISSION: "#1b7f3b",
    Outcome.COLLIDED: "#b3261e",
    Outcome.HELD: "#b26a00",
    Outcome.FAILSAFE: "#b3261e",
    Outcome.TOOK_OVER: "#5a5a5a",
    Outcome.ENDED: "#2c5aa0",
}


@dataclass(frozen=True)
class Moment:
    """A time on the companion's clock (s) worth a look; ``where_ne_m`` in the map's frame."""

    t_s: float
    kind: str  # start, evasion, hold, failsafe, mode, collision, goal, end
    label: str


@dataclass(frozen=True)
class Verdict:
    outcome: Outcome
    text: str

    @property
    def colour(self) -> str:
        return COLOURS[self.outcome]


def _runs(values: np.ndarray, wanted) -> list[int]:
    """Indices where a run of ``wanted`` values begins."""
    hit = np.array([v in wanted for v in values], bool)
    return [int(i) for i in np.flatnonzero(hit & ~np.r_[False, hit[:-1]])]


def collision(run: RunData) -> tuple[float | None, str, tuple[float, float] | None]:
    """(time on the companion's clock or None when the clocks are not tied, with what, where
    in the world) of the first collision, or (None, "", None)."""
    m = run.metrics or {}
    if not m.get("collided"):
        return None, "", None
    off = run.clock_offset_s
    if m.get("collision_t_s") is not None:
        t = None if off is None else m["collision_t_s"] + off
        where = m.get("collision_ne_m")
        return t, m.get("collision_with", ""), None if where is None else tuple(where)
    listed = m.get("collisions")  # a process run's from before one metrics record
    first = listed[0] if isinstance(listed, list) and listed else {}
    pos = first.get("position_ned_m")
    t = None if off is None or first.get("t_s") is None else first["t_s"] + off
    return t, first.get("with", ""), None if pos is None else (pos[0], pos[1])


def moments(run: RunData) -> list[Moment]:
    t = run.t_s
    if len(t) == 0:
        return []
    out: list[Moment] = []
    left = run.column("left")
    flowing = np.flatnonzero(np.isfinite(left))
    if len(flowing):
        out.append(Moment(float(t[flowing[0]]), "start", "first flow"))
    guard = run.frames.get("guard", np.array([""] * len(t), dtype=object))
    right = np.nan_to_num(run.column("right_m_s"))
    ev = np.flatnonzero((guard == "evading_ahead") | (np.abs(right) >= 0.3))
    if len(ev):
        out.append(Moment(float(t[ev[0]]), "evasion", "first evasion"))
    for k, i in enumerate(_runs(guard, HOLD_GUARDS)[:MAX_HOLDS], 1):
        out.append(Moment(float(t[i]), "hold", f"hold {k}"))
    reason = run.frames.get("reason", np.array([""] * len(t), dtype=object))
    seen = set()
    for i in range(1, len(t)):
        r = reason[i]
        if r != reason[i - 1] and r not in ("engaged", "no_frame_yet") and r not in seen:
            seen.add(r)
            out.append(Moment(float(t[i]), "failsafe", STATE_WHY.get(r, r)))
    mode = run.frames.get("mode", np.array([""] * len(t), dtype=object))
    for i in range(1, len(t)):
        if mode[i] != mode[i - 1]:
            out.append(Moment(float(t[i]), "mode", f"mode {mode[i - 1]} -> {mode[i]}"))
    tc, with_, _ = collision(run)
    if tc is not None:
        out.append(Moment(tc, "collision", f"collision ({with_})" if with_ else "collision"))
    m = run.metrics or {}
    off = run.clock_offset_s
    if m.get("goal_reached") and m.get("flight_time_s") and off is not None:
        out.append(Moment(m["flight_time_s"] + off, "goal", "goal reached"))
    out.append(Moment(float(t[-1]), "end", "last frame"))
    return sorted(out, key=lambda x: x.t_s)


def _at(run: RunData, t_s: float | None) -> str:
    return "" if t_s is None or not math.isfinite(t_s) else f" at t = {t_s:.1f} s"


def verdict(run: RunData) -> Verdict:
    s, m = run.summary, run.metrics or {}
    exit_reason = s.get("exit_reason") or ""
    stop = s.get("stop")
    ms = moments(run)
    holds = [x for x in ms if x.kind == "hold"]
    if m.get("collided"):
        tc, with_, where = collision(run)
        place = f" at ({where[0]:.1f} N, {where[1]:.1f} E) m" if where else ""
        when = _at(run, tc) if tc is not None else " (SITL clock, not tied to the companion's)"
        return Verdict(Outcome.COLLIDED, f"Collided with {with_ or 'an obstacle'}{when}{place}.")
    if run.mission is not None:
        legs = run.mission.get("legs", [])
        if not legs and m.get("exit_reason") == "mission_complete":
            return Verdict(Outcome.MISSION, "Mission complete: its script ran to the end.")
        ok = sum(1 for leg in legs if leg.get("end") in ("arrived", "turned", "held"))
        if legs and ok == len(legs):
            return Verdict(Outcome.MISSION, f"Mission complete: all {ok} legs done.")
        ends = ", ".join(str(leg.get("end")) for leg in legs) or "no leg flown"
        return Verdict(Outcome.HELD, f"Mission incomplete: {ok} of {len(legs)} legs ({ends}).")
    if m.get("goal_reached"):
        return Verdict(Outcome.REACHED, f"Reached the goal in {m.get('flight_time_s', 0):.1f} s.")
    if exit_reason == "pilot_took_over" or (stop and "pilot" in str(stop)):
        return Verdict(Outcome.TOOK_OVER, f"The pilot took over; the companion stopped ({stop}).")
    failsafes = [x for x in ms if x.kind == "failsafe" and x.label not in ("commanding",)]
    if exit_reason in ("camera_lost", "exception") or (failsafes and exit_reason != "duration"):
        why = failsafes[0].label if failsafes else EXIT_WHY.get(exit_reason, exit_reason)
        return Verdict(
            Outcome.FAILSAFE,
            f"Stopped by a failsafe: {why}{_at(run, failsafes[0].t_s if failsafes else None)}.",
        )
    if m.get("exit_reason") == "blocked" or (holds and _held_at_end(run)):
        since = holds[-1].t_s if holds else None
        return Verdict(
            Outcome.HELD,
            f"Held: boxed in ahead and on both sides, since{_at(run, since)[3:] or ' the start'}"
            " (no way it could see).",
        )
    short = _held_short_since(run)
    if short is not None and exit_reason in ("duration", "condition"):
        progress = m.get("progress_fraction")
        way = f"; {100 * progress:.0f}% of the way to the goal" if progress is not None else ""
        return Verdict(
            Outcome.HELD,
            f"Held short of what is ahead from t = {short:.1f} s to the end, searching"
            f" sideways for a way it could see{way}.",
        )
    progress = m.get("progress_fraction")
    way = f"; {100 * progress:.0f}% of the way to the goal" if progress is not None else ""
    truth = "" if run.has_truth else " No truth on a board: this is the companion's view."
    return Verdict(
        Outcome.ENDED,
        f"Ended: {EXIT_WHY.get(exit_reason, exit_reason or 'unknown')}{way}.{truth}",
    )


def _held_at_end(run: RunData) -> bool:
    guard = run.frames.get("guard")
    return guard is not None and len(guard) > 0 and guard[-1] in HOLD_GUARDS


HELD_SHORT_S = 5.0  # this long at the end handling what is ahead, hardly moving: held short
HELD_SPEED_M_S = 0.25


def _held_short_since(run: RunData) -> float | None:
    """When the flight's last stretch of the frontal stage's non-clear phases began, if it
    lasted to the end for at least HELD_SHORT_S at a median speed under HELD_SPEED_M_S."""
    phase, t = run.frames.get("phase"), run.t_s
    if phase is None or len(t) == 0 or not any(phase):
        return None
    clear = np.flatnonzero(phase == "clear")
    k = int(clear[-1]) + 1 if len(clear) else 0
    if k >= len(t) or t[-1] - t[k] < HELD_SHORT_S:
        return None
    speed = np.hypot(run.column("vn_m_s")[k:], run.column("ve_m_s")[k:])
    speed = speed[np.isfinite(speed)]
    if not len(speed) or float(np.median(speed)) >= HELD_SPEED_M_S:
        return None
    return float(t[k])
