"""The report's reading of a run: the verdict and the key moments from the files alone (every
way a flight ends), the folder layouts it finds, and what it refuses."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from beesight.companion.loop.flight_log import FRAME_COLUMNS
from beesight.companion.report.data import ReportError, load_run
from beesight.companion.report.page import render
from beesight.companion.report.verdict import Outcome, moments, verdict


def write_run(folder, n=50, summary=None, metrics=None, sitl=None, **columns):
    """A run folder: frames.csv of ``n`` frames at 10 Hz (``columns`` override, per frame)."""
    folder.mkdir(parents=True, exist_ok=True)
    base = {
        "time_s": lambda i: 3.0 + 0.1 * i,
        "frame": lambda i: 30 + i,
        "left": lambda i: 2.0,
        "middle": lambda i: 1.0,
        "right": lambda i: 2.0,
        "guard": lambda i: "normal",
        "forward_m_s": lambda i: 1.0,
        "right_m_s": lambda i: 0.0,
        "mode": lambda i: "GUIDED",
        "reason": lambda i: "engaged",
        "north_m": lambda i: 0.1 * i,
        "east_m": lambda i: 0.0,
        "vn_m_s": lambda i: 1.0,
        "ve_m_s": lambda i: 0.0,
        "yaw_rad": lambda i: 0.0,
        "phase": lambda i: "clear",
    }
    base |= columns
    with open(folder / "frames.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(FRAME_COLUMNS)
        for i in range(n):
            w.writerow([base[c](i) if c in base else "" for c in FRAME_COLUMNS])
    summary = {"exit_reason": "duration", "frames": n, "failsafe_frames": {"engaged": n}} | (
        summary or {}
    )
    (folder / "summary.json").write_text(json.dumps(summary))
    if metrics is not None:
        (folder / "metrics.json").write_text(json.dumps(metrics))
    if sitl is not None:
        (folder / "sitl.json").write_text(json.dumps(sitl))
    return folder


def test_a_board_run_that_flew_its_time_says_there_is_no_truth(tmp_path):
    run = load_run(write_run(tmp_path / "fly"))
    v = verdict(run)
    assert v.outcome is Outcome.ENDED and "flew its set time" in v.text and "No truth" in v.text
    assert run.kind == "board"
    fwd, right = run.body_velocity_m_s()
    assert np.allclose(fwd, 1.0) and np.allclose(right, 0.0)


def test_a_collision_is_named_with_its_time_on_the_companions_clock_and_place(tmp_path):
    metrics = {
        "collided": True,
        "collision_t_s": 2.5,
        "collision_with": "crate",
        "collision_ne_m": [4.0, -0.5],
    }
    sitl = {"kind": "lockstep", "clock_offset_s": 3.3, "origin_ne_m": [0, 0], "world": {}}
    run = load_run(write_run(tmp_path / "r", metrics=metrics, sitl=sitl))
    v = verdict(run)
    assert v.outcome is Outcome.COLLIDED
    assert v.text == "Collided with crate at t = 5.8 s at (4.0 N, -0.5 E) m."
    assert [m.t_s for m in moments(run) if m.kind == "collision"] == [pytest.approx(5.8)]


def test_the_pilot_taking_over_a_camera_lost_and_a_hold_each_say_so(tmp_path):
    took = write_run(
        tmp_path / "a",
        summary={"exit_reason": "pilot_took_over", "stop": "pilot took over: LOITER"},
        mode=lambda i: "GUIDED" if i < 30 else "LOITER",
        reason=lambda i: "engaged" if i < 30 else "pilot_took_over",
    )
    v = verdict(load_run(took))
    assert v.outcome is Outcome.TOOK_OVER
    assert any(m.label == "mode GUIDED -> LOITER" for m in moments(load_run(took)))
    lost = write_run(
        tmp_path / "b",
        summary={"exit_reason": "camera_lost"},
        reason=lambda i: "engaged" if i < 20 else "camera_lost",
    )
    v = verdict(load_run(lost))
    assert (
        v.outcome is Outcome.FAILSAFE
        and v.text == "Stopped by a failsafe: camera lost at t = 5.0 s."
    )
    held = write_run(
        tmp_path / "c",
        guard=lambda i: "normal" if i < 10 else "blocked_ahead",
        phase=lambda i: "clear" if i < 10 else "blocked",
    )
    v = verdict(load_run(held))
    assert v.outcome is Outcome.HELD and "since t = 4.0 s" in v.text


def test_a_processes_run_is_read_from_its_fly_and_sitl_folders(tmp_path):
    write_run(tmp_path / "fly")
    (tmp_path / "sitl").mkdir()
    (tmp_path / "sitl" / "trajectory.csv").write_text(
        "t_s,north_m,east_m,down_m,vn_m_s,ve_m_s,vd_m_s,yaw_rad,clearance_m\n"
        "0.1,0,0,-1.5,1,0,0,0,1\n0.2,0.1,0,-1.5,1,0,0,0,1\n"
    )
    (tmp_path / "metrics.json").write_text(
        json.dumps({"collided": False, "goal_reached": True, "flight_time_s": 20.0})
    )
    run = load_run(tmp_path)
    assert run.companion_dir == tmp_path / "fly" and run.truth is not None
    assert verdict(run).outcome is Outcome.REACHED
    page = render(run, plotly_js="plotly.min.js")
    assert 'src="plotly.min.js"' in page and "Reached the goal in 20.0 s." in page
    assert "flight_time_s" not in page, "labels, not raw keys"


def test_a_folder_that_is_not_a_run_is_refused_by_name(tmp_path):
    with pytest.raises(ReportError, match="not a run folder"):
        load_run(tmp_path)
    with pytest.raises(ReportError, match="no such run folder"):
        load_run(tmp_path / "missing")
    write_run(tmp_path / "bad")
    (tmp_path / "bad" / "summary.json").write_text("{not json")
    with pytest.raises(ReportError, match="summary.json: not JSON"):
        load_run(tmp_path / "bad")


def test_held_short_searching_to_the_end_is_a_hold_not_a_timeout(tmp_path):
    searching = write_run(
        tmp_path / "s",
        n=120,
        phase=lambda i: "clear" if i < 40 else ("braking" if i % 7 else "remeasuring"),
        vn_m_s=lambda i: 1.0 if i < 40 else 0.05,
        metrics={"collided": False, "goal_reached": False, "progress_fraction": 0.38},
    )
    v = verdict(load_run(searching))
    assert v.outcome is Outcome.HELD
    assert v.text.startswith("Held short of what is ahead from t = 7.0 s") and "38%" in v.text
    moving = write_run(tmp_path / "m", n=120, phase=lambda i: "clear" if i < 40 else "evading")
    assert verdict(load_run(moving)).outcome is Outcome.ENDED, "evading at speed is no hold"
