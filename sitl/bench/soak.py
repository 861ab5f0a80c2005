"""``beesight bench soak``: one long lockstep flight with memory and per-frame time sampled
each simulated minute; growth beyond noise would show a leak.

It flies: the corridor there and back, over and over (a mission script: to the far end,
turn round, home, turn round, ...), through the deployed loop, so the soak exercises vision,
the frontal stage, the turns and the legs, not a vehicle hovering where it cannot see."""

from __future__ import annotations

import dataclasses
import math
import statistics
from pathlib import Path

from beesight.companion.loop.flight_log import rss_mb
from beesight.companion.mission.script import MissionScript
from beesight.sitl.flights.flight import LockstepFlight
from beesight.sitl.flights.sim import configure
from beesight.sitl.world.files import load_world

FAR_END_M = 24.0  # straight_corridor: its end wall is at 30 m


def there_and_back(m) -> list:
    """The soak's mission: the corridor there and back until the harness ends it."""
    legs = []
    while m.should_stop is None or not m.should_stop():
        for step in (
            lambda: m.fly_to((FAR_END_M, 0.0), timeout_s=90.0),
            lambda: m.turn_by(180.0),
            lambda: m.return_home(timeout_s=90.0),
            lambda: m.turn_by(180.0),
        ):
            legs.append(step())
            if not legs[-1].ok:
                return legs
    return legs


def run(
    world_name: str = "straight_corridor", minutes: float = 30.0, mission: bool = True
) -> list[dict]:
    """``mission``: fly the corridor there and back (default); off, plain avoidance along the
    heading (for a world with no far end to turn at)."""
    cfg = configure(None, world_name, None, None, None)
    world = dataclasses.replace(load_world(world_name), goal=None)  # fly on, never "arrive"
    script = MissionScript(Path(__file__), there_and_back, world_name, None) if mission else None
    flight = LockstepFlight(cfg, world, duration_s=60.0 * minutes, script=script)
    flight.keep_frames = 100  # bounded records: growth would then be a leak
    samples: list[dict] = []
    minute: list[float] = []  # this simulated minute's per-frame times (vision + control)
    points: list[int] = []
    next_s = [60.0]

    def sample(t_s: float) -> None:
        loop = flight.mission.loop
        if loop is not None and loop.process_ms:
            minute.append(loop.process_ms[-1])
            points.append(loop.controller.frontal.point_count)
        if t_s + 1e-9 < next_s[0]:
            return
        next_s[0] += 60.0
        samples.append(
            {
                "t_min": round(t_s / 60.0, 2),
                "rss_mb": round(rss_mb(), 1),
                "frame_ms_median": round(statistics.median(minute), 3) if minute else None,
                "points": max(points, default=0),
            }
        )
        minute.clear()
        points.clear()

    flight.on_frame = sample
    result = flight.run()
    what = "there and back" if mission else "no goal"
    print(
        f"beesight bench soak: {world_name} ({what}), {minutes:g} simulated minutes, "
        f"ended: {result.metrics.exit_reason} at {result.metrics.flight_time_s / 60:.1f} min; "
        f"collided: {result.metrics.collided}"
    )
    if result.mission is not None:
        legs = result.mission.legs
        ends = [leg.end.value for leg in legs]
        pairs = zip(legs, legs[1:], strict=False)
        flown = sum(math.dist(a.position_ne_m, b.position_ne_m) for a, b in pairs)
        print(
            f"legs: {len(ends)}, {ends.count('arrived')} arrived, {flown:.0f} m between their "
            f"ends; last: {ends[-1:]}"
        )
    print(f"{'t (min)':>8}{'RSS MB':>9}{'frame ms':>10}{'points':>8}")
    for s in samples:
        print(
            f"{s['t_min']:>8}{s['rss_mb']:>9}{s['frame_ms_median'] or float('nan'):>10.3f}"
            f"{s['points']:>8}"
        )
    if len(samples) > 2:
        growth = samples[-1]["rss_mb"] - samples[1]["rss_mb"]
        print(
            f"RSS growth after the first minute: {growth:+.1f} MB; real-time factor "
            f"{result.metrics.real_time_factor:.1f}x"
        )
    return samples
