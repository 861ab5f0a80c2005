"""Flights of the obstacle map's findings (issue: never move where it has not seen): held
short of a beam in a 3 m corridor it never slides into a wall it saw on the way in, and a
person pacing across the path is waited for short of their lane. Each fails with the map
off (``map_enabled = false``), as the surface memory alone flew them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from beesight.sitl.flights.flight import LockstepFlight
from beesight.sitl.flights.sim import configure
from beesight.sitl.world.files import load_world


def fly(
    world: str,
    seed: int,
    map_enabled: bool = True,
    duration_s: float | None = None,
    inward_lanes: bool = True,
):
    cfg = configure(None, world, "center_flying_speed", None, seed)
    c = cfg.control
    frontal = dataclasses.replace(c.frontal, map_enabled=map_enabled, inward_lanes=inward_lanes)
    cfg = dataclasses.replace(cfg, control=dataclasses.replace(c, frontal=frontal))
    w = load_world(world)
    flight = LockstepFlight(cfg, w, duration_s or w.goal.time_limit_s)
    return flight, flight.run()


@pytest.mark.parametrize("seed", [0, 2])
def test_held_short_of_a_beam_it_searches_only_within_the_corridor(seed):
    """The beam leaves 0.6 m, too narrow: the vehicle is held short of it and searches
    between the walls for the whole minute, never touching one (with the map off, seed 2
    slides into the left wall 38 s in; seeds 2 and 4 of 0-5 collide)."""
    _, r = fly("beam_dead_end", seed)
    m = r.metrics
    assert not m.collided and m.min_clearance_m > 0.35, m
    north = np.array([s.pos[0] for s in r.samples])
    east = np.array([s.pos[1] for s in r.samples])
    assert north.max() < 12.0 - 0.2 - 0.25, "held short of the beam"
    assert np.abs(east).max() < 1.4 - 0.25 - 0.1, "within the corridor, off its walls"


def _lane_gap_m(flight, r) -> float:
    """How near the vehicle's edge came to the person's lane while they walked (m)."""
    person = next(b for b in flight.world.boxes if b.label == "person")
    motion = person.motion
    walking_until_s = motion.start_delay_s + 16.0 / motion.speed_m_s  # 5 crossings of 3.2 m
    lane_edge_m = person.center_ne_m[0] - person.size_m[0] / 2
    gaps = [
        lane_edge_m - s.pos[0] for s in r.samples if motion.start_delay_s < s.t_s < walking_until_s
    ]
    return min(gaps) - 0.25  # the vehicle's radius 0.25 m


def test_a_person_pacing_across_the_path_is_waited_for_short_of_their_lane():
    """The person walks across the hall 12 m ahead five times, then stands by the right
    wall: while they walk, the vehicle stays short of the lane they walk in (at least 0.3 m
    from its edge; the stop distance, 1 m, needs lanes kept longer than the default 2 s,
    which held vehicles in the way of `dynamic`'s crate); then it goes on to the goal. Over
    eight seeds, none collides and every one reaches the goal; six or more wait short of the
    lane (measured 2026-12-18: six; seed 0 crosses it in the last 0.5 s of the last
    crossing, the person 1.3 m off walking away, and seed 4 comes 0.14 m from it; with the
    map off, six of the eight collide)."""
    gaps = []
    for seed in range(8):
        flight, r = fly("person_crossing", seed)
        assert not r.metrics.collided and r.metrics.goal_reached, (seed, r.metrics)
        gaps.append(_lane_gap_m(flight, r))
    assert sum(g >= 0.3 for g in gaps) >= 6, np.round(gaps, 2)


@pytest.mark.parametrize("inward_lanes", [True, False])
def test_a_slow_pacer_walking_toward_the_path_is_kept_clear_of(inward_lanes):
    """The person paces across the hall 11 m ahead at 0.6 m/s, too slowly (and a few metres
    off, too narrowly: one column of the flow grid) to be seen crossing the image centre;
    walking toward the path from beside it, their samples add up and close the path at
    their depth. The vehicle waits while they come and passes behind them, never within
    0.3 m of them; with ``inward_lanes = false`` (only what crosses the image centre closes
    a lane, as before) the same flight flies into them. One seed: `bench flights --worlds
    slow_pacer` gives the rate."""
    flight, r = fly("slow_pacer", 4, inward_lanes=inward_lanes)
    m = r.metrics
    if not inward_lanes:
        assert m.collided and m.collision_with == "pacer", m
        return
    assert not m.collided and m.goal_reached, m
    assert m.min_clearance_m - 0.25 >= 0.3, m.min_clearance_m  # the vehicle's radius 0.25 m
    # the per-frame log (frames.csv's evidence columns) explains the wait: held with nothing
    # in the path by the camera's profile, the map's forward clearance (to the lane the
    # person walks) under the stop distance, after the stage saw them move
    stop_m = flight.cfg.control.frontal.stop_distance_m
    held = [
        f
        for f in r.frames
        if f.t_s > 2.0
        and f.frontal
        and f.sent
        and f.frontal.ahead_m > 3.0
        and f.sent.forward_m_s <= 0.05
    ]
    assert len(held) > 30, len(held)
    by_lane = [f for f in held if f.frontal.map_forward_m < stop_m]
    assert len(by_lane) >= 0.9 * len(held), (len(by_lane), len(held))
    before = [f.frontal for f in r.frames if f.frontal and f.t_s <= by_lane[0].t_s]
    assert any(e.moving_ahead or e.moving_inward for e in before), "a lane where nothing moved"


def test_with_the_map_off_the_person_is_hit_and_the_walls_come_nearer():
    """The flights above with the map off: the proof that they test the map. Person
    crossing seed 0 flies into the person or into their lane. In ``beam_dead_end`` the
    vehicle no longer slides into a wall without the map (since the looming is fitted per
    tile, 2026-12-18: 0 of 30 collide), but it comes nearer the walls:
    over seeds 0-5 the closest approach is on average at least 5 cm nearer (measured: 0.56
    m with the map, 0.44 m without)."""
    flight, r = fly("person_crossing", 0, map_enabled=False)
    assert r.metrics.collided or _lane_gap_m(flight, r) < 0.3, r.metrics
    on, off = (
        [fly("beam_dead_end", seed, map_enabled=m)[1].metrics.min_clearance_m for seed in range(6)]
        for m in (True, False)
    )
    assert min(on) > 0.35, on
    assert np.mean(on) - np.mean(off) >= 0.05, (on, off)
