"""Missions that go somewhere: the leg geometry, and mission scripts flown in the lockstep
SITL on both autopilot personalities (the same Mission code a board runs)."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from beesight.companion.mission import Mission
from beesight.companion.mission.course import GlobalTarget, Leg, Target, heading_error_rad
from beesight.companion.mission.navigation import EventKind, LegEnd
from beesight.companion.mission.script import example_missions, load_script
from beesight.config.errors import ConfigError
from beesight.sitl.flights.flight import LockstepFlight
from beesight.sitl.flights.lockstep import build_rig
from beesight.sitl.flights.sim import configure
from beesight.sitl.world.files import load_world

REPO = Path(__file__).resolve().parents[2]


def test_a_leg_knows_the_side_and_the_distance_to_go():
    leg = Leg((0.0, 0.0), Target(10.0, 0.0))
    assert leg.bearing_rad == 0.0
    assert leg.cross_track_m((5.0, 1.0)) == pytest.approx(1.0), "east of a northward line: right"
    assert leg.cross_track_m((5.0, -2.0)) == pytest.approx(-2.0)
    assert leg.along_to_go_m((4.0, 3.0)) == pytest.approx(6.0)
    east = Leg((0.0, 0.0), Target(0.0, 10.0))
    assert east.bearing_rad == pytest.approx(math.pi / 2)
    assert east.cross_track_m((1.0, 5.0)) == pytest.approx(-1.0), "north of an eastward line: left"
    # the offset as the vehicle's right axis sees it: facing the line's way, the same; facing
    # back along it, the other way round
    assert leg.course((5.0, 1.0), 0.0).offset_right_m == pytest.approx(1.0)
    assert leg.course((5.0, 1.0), math.pi).offset_right_m == pytest.approx(-1.0)
    assert leg.course((5.0, 1.0), math.pi).to_go_m == 0.0
    assert heading_error_rad(math.radians(10), math.radians(350)) == pytest.approx(math.radians(20))


def test_a_latitude_longitude_target_is_placed_in_the_local_frame():
    here = (-35.363261, 149.165230)  # ArduPilot's SITL home
    north = GlobalTarget(here[0] + 0.001, here[1]).local(here[0], here[1], (5.0, -2.0))
    assert north.north_m == pytest.approx(5.0 + 111.32, abs=0.05) and north.east_m == -2.0
    east = GlobalTarget(here[0], here[1] + 0.001).local(here[0], here[1], (0.0, 0.0))
    assert east.east_m == pytest.approx(111.32 * math.cos(math.radians(here[0])), abs=0.05)


def test_a_script_without_run_is_named(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text("WORLD = 'corner'\n")
    with pytest.raises(ConfigError, match=r"m\.py.*run"):
        load_script(bad)
    with pytest.raises(ConfigError, match="no such mission script"):
        load_script(tmp_path / "missing.py")


def _fly(script, seed=0, autopilot="ardupilot", duration_s=200.0):
    cfg = configure(None, script.world, None, None, seed, autopilot)
    return LockstepFlight(cfg, load_world(script.world), duration_s, script=script).run()


EXAMPLES = [p.stem for p in example_missions()]


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
@pytest.mark.parametrize("name", EXAMPLES)
def test_each_example_mission_arrives_at_every_target(name, autopilot):
    script = load_script(REPO / "config" / "missions" / f"{name}.py")
    r = _fly(script, seed=1, autopilot=autopilot)
    legs = r.mission.legs
    assert not r.metrics.collided, r.metrics.collision_with
    if name in ("corridor_avoidance", "until_goal"):  # avoidance only: no targets, no legs
        assert not legs and r.metrics.exit_reason == "mission_complete", r.metrics.exit_reason
        return
    assert len(legs) == len(r.mission.targets) >= 2
    assert all(leg.end is LegEnd.ARRIVED for leg in legs), [leg.end for leg in legs]
    assert r.metrics.exit_reason == "mission_complete"
    for t, leg in zip(r.mission.targets, legs, strict=True):
        assert math.dist(leg.position_ne_m, t.ne_m) <= t.radius_m + 1e-6
    kinds = [e.kind for e in r.mission.events]
    assert kinds.count(EventKind.ARRIVED) == len(legs) and EventKind.ENGAGED in kinds
    if name in ("corner_turn", "maze_route"):
        assert r.metrics.goal_reached, "the world's goal region reached by the mission"


def test_seeds_change_a_mission_flight():
    script = load_script(REPO / "config" / "missions" / "corner_turn.py")
    a, b = _fly(script, seed=2), _fly(script, seed=3)
    assert a.mission.legs[0].position_ne_m != b.mission.legs[0].position_ne_m


def _rig_mission(world_name, events=None):
    cfg = configure(None, world_name, None, None, 0)
    rig = build_rig(cfg, load_world(world_name))
    m = Mission(rig.link, rig.camera, cfg, print_status=False, write_logs=False, on_event=events)
    m.wait_ready()
    m.set_mode("GUIDED")
    m.arm()
    m.takeoff(1.5)
    return rig, m


def test_turns_hover_in_place_and_face_the_heading():
    rig, m = _rig_mission("straight_corridor")
    try:
        before = rig.runner.vehicle.state.position_ned_m
        r = m.turn_to(90.0)
        assert r.end is LegEnd.TURNED
        assert math.degrees(rig.runner.vehicle.state.yaw_rad) == pytest.approx(90.0, abs=4.0)
        r = m.turn_by(-135.0)
        assert r.ok
        assert math.degrees(m.state.yaw_rad) == pytest.approx(-45.0, abs=4.0)
        held = m.hold(2.0)
        assert held.end is LegEnd.HELD
        after = rig.runner.vehicle.state.position_ned_m
        assert math.dist(before[:2], after[:2]) < 0.3, "turned and held in place"
    finally:
        m.close()
        rig.runner.close()


def test_the_pilot_taking_over_ends_the_leg_and_it_says_so():
    seen = []
    rig, m = _rig_mission("straight_corridor", events=seen.append)
    runner = rig.runner
    try:
        m.nav.legs.clear()
        runner_time0 = runner.time_s

        def pilot():
            return runner.time_s - runner_time0 > 6.0

        m.should_stop = None
        orig = m.link.poll

        def poll(block_s=0.0):
            if pilot() and runner.autopilot.mode != runner.autopilot.mode_number("LOITER"):
                runner.take_over("LOITER", "pilot")
            return orig(block_s)

        m.link.poll = poll
        r = m.fly_to((24.0, 0.0), timeout_s=60.0)
        assert r.end is LegEnd.PILOT_TOOK_OVER
        assert r.duration_s < 12.0, "ended at the take-over, not at the timeout"
        assert EventKind.PILOT_TOOK_OVER in [e.kind for e in seen]
        # and nothing more is commanded: the next leg does not start
        assert m.fly_to((0.0, 0.0)).end is LegEnd.PILOT_TOOK_OVER
    finally:
        m.close()
        runner.close()


def test_blocked_it_looks_both_ways_turns_and_detours(tmp_path):
    """``when_blocked="turn"`` in the corner world toward a target behind its far wall (no
    way there): blocked, it looks a quarter turn each way (the scan's event says what each
    look measured), turns, flies the detour, faces the target again and, with no turns
    left, ends ``blocked``: never into a wall. With the default policy the same leg ends
    at the first block."""
    script = tmp_path / "m.py"
    script.write_text(
        "WORLD = 'corner'\n"
        "def run(m):\n"
        "    return m.fly_to((30.0, 0.0), when_blocked='turn', max_turns=1, timeout_s=240.0)\n"
    )
    # each hold searches up to remeasure_max_m (10 m) each way before it is blocked: ~160 s
    r = _fly(load_script(script), seed=0, duration_s=300.0)
    leg = r.mission.legs[0]
    kinds = [e.kind for e in r.mission.events]
    assert not r.metrics.collided, r.metrics.collision_with
    assert leg.end is LegEnd.BLOCKED and leg.turns == 1
    scan = kinds.index(EventKind.SCANNED)
    assert kinds.count(EventKind.TURNED) >= 4, "two looks, the turn back to face, the detour"
    assert EventKind.LEG_STARTED in kinds[scan:], "flew the detour after the scan"
    assert kinds.count(EventKind.BLOCKED) == 1 and kinds[-1] is EventKind.BLOCKED
    script.write_text(
        "WORLD = 'corner'\ndef run(m):\n    return m.fly_to((30.0, 0.0), timeout_s=150.0)\n"
    )
    r = _fly(load_script(script), seed=0)
    assert not r.metrics.collided and r.mission.legs[0].end is LegEnd.BLOCKED
    assert EventKind.SCANNED not in [e.kind for e in r.mission.events]


def test_sim_mission_writes_the_run_folder_with_the_route(tmp_path):
    out = tmp_path / "run"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "beesight.companion.cli",
            "sim",
            "--mission",
            str(REPO / "config" / "missions" / "corner_turn.py"),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    assert "mission_complete" in p.stdout
    record = json.loads((out / "mission.json").read_text())
    assert [leg["end"] for leg in record["legs"]] == ["arrived", "arrived"]
    assert record["goal_reached"] is True
    page = (out / "report.html").read_text()
    assert "Mission complete: all 2 legs done." in page and "The mission's legs" in page
    assert dataclasses.is_dataclass(load_script(REPO / "config" / "missions" / "corner_turn.py"))
