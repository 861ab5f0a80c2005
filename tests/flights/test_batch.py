"""Batch comparisons: every combination flown under identical conditions."""

import csv
from dataclasses import fields
from pathlib import Path

import pytest

from beesight.companion.mission.outcomes import LegEnd, LegResult
from beesight.sitl.bench.flights import FlightJob, fly_job, markdown, run_batch, summarise, wilson
from beesight.sitl.bench.outcomes import FlightOutcome, classify
from beesight.sitl.flights.metrics import FlightMetrics
from beesight.sitl.flights.records import MissionRecord


def test_batch_runs_every_combination_in_parallel_and_matches_single_flights(tmp_path):
    results = run_batch(
        ["straight_corridor"],
        ["center_flying", "turn_at_threshold"],
        ["lucas_kanade"],
        1,
        tmp_path,
        duration_s=5.0,
        workers=2,
        progress=False,
    )
    assert {(r["model"], r["seed"]) for r in results} == {
        ("center_flying", 0),
        ("turn_at_threshold", 0),
    }
    single = fly_job(FlightJob("straight_corridor", "center_flying", "lucas_kanade", 0, 5.0, None))
    parallel = next(r for r in results if r["model"] == "center_flying")
    for key in ("min_clearance_m", "path_length_m", "exit_reason", "mean_speed_m_s"):
        assert parallel[key] == single[key], key
    with open(tmp_path / "summary.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 and rows[0]["flights"] == "1"
    assert (tmp_path / "summary.md").read_text().startswith("| autopilot | world | model |")
    assert (tmp_path / "comparison.png").stat().st_size > 1000
    assert (tmp_path / "flights.csv").is_file()
    page = (tmp_path / "index.html").read_text()
    for r in results:  # each flight's report, linked from the comparison page
        assert Path(r["report"]).is_file()
        assert f'href="{Path(r["report"]).relative_to(tmp_path)}"' in page


def _metrics(**kw) -> FlightMetrics:
    base = dict.fromkeys(f.name for f in fields(FlightMetrics))
    base |= {"exit_reason": "timeout", "collided": False, "goal_reached": False}
    base |= {"collision_with": "", "mean_speed_m_s": 1.0, "max_speed_m_s": 1.0}
    return FlightMetrics(**(base | kw))


def test_each_flight_gets_one_outcome_from_its_typed_records():
    flights = [
        _metrics(goal_reached=True, exit_reason="goal_reached"),
        _metrics(collided=True, exit_reason="collision"),
        _metrics(goal_reached=True, collided=True, exit_reason="collision"),  # hit first
        _metrics(exit_reason="blocked"),
        _metrics(),
        _metrics(mean_speed_m_s=0.001),  # held still all flight: it could not see
    ]
    got = [classify(m) for m in flights]
    Fo = FlightOutcome
    held = Fo.HELD_BLOCKED
    assert got == [Fo.SUCCESS, Fo.COLLISION, Fo.COLLISION, held, Fo.TIMEOUT, held]
    leg = LegResult(LegEnd.BLOCKED, None, (0.0, 0.0), 1.0)
    mission = MissionRecord("m.py", [], [leg], [], False)
    assert classify(_metrics(exit_reason="mission_incomplete"), mission) is Fo.HELD_BLOCKED
    assert classify(_metrics(exit_reason="mission_complete"), mission) is Fo.SUCCESS
    with pytest.raises(ValueError):  # an end no flight has is refused, not counted as one
        classify(_metrics(exit_reason="goal reached"))


def test_summary_counts_each_outcome_with_a_wilson_interval():
    base = {"world": "w", "model": "m", "flow": "f", "mean_speed_m_s": 1.0}
    base |= {"centring_error_m": None, "real_time_factor": 10.0}
    counts = {"success": 1, "collision": 2, "held_blocked": 2, "timeout": 1}
    rows = summarise([dict(base, outcome=o) for o, n in counts.items() for _ in range(n)])
    r = rows[0]
    assert (r["success"], r["collision"], r["held_blocked"], r["timeout"]) == (1, 2, 2, 1)
    assert r["success_rate"] == 0.167 and r["success_95ci"] == "0.03-0.56"
    assert "| w | m | f | 6 | 1 | 2 | 2 | 1 | 0.167 | 0.03-0.56 |" in markdown(rows)


def test_wilson_interval_is_honest_at_the_ends():
    lo, hi = wilson(10, 10)
    assert hi == 1.0 and round(lo, 3) == 0.722, "10 of 10 does not prove 100%"
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and round(hi, 3) == 0.278
    lo, hi = wilson(9, 10)
    assert round(lo, 3) == 0.596 and round(hi, 3) == 0.982


def test_ray_gives_the_same_results_as_the_local_pool(tmp_path):
    """On a local Ray instance (the ray extra, installed by .ci/install)."""
    # a fixed latency: the measured one is this machine's, and may round differently per run
    cfg = tmp_path / "fixed.toml"
    cfg.write_text('[sitl]\ncompute_latency = "fixed"\ncompute_latency_ms = 20.0\n')
    args = (["straight_corridor"], ["center_flying"], ["lucas_kanade"], 2)
    kw = {"duration_s": 4.0, "config": str(cfg), "progress": False}
    local = run_batch(*args, tmp_path / "local", workers=2, **kw)
    remote = run_batch(*args, tmp_path / "ray", ray="local", **kw)

    def comparable(rows):
        return sorted(
            (r["seed"], {k: v for k, v in r.items() if k not in ("real_time_factor", "report")})
            for r in rows
        )

    assert [r for _, r in comparable(local)] == [r for _, r in comparable(remote)]


def test_a_bad_world_name_fails_before_any_flight(tmp_path, monkeypatch):
    """``--worlds maze doorway`` (no such world): the error names the built-in worlds at
    once, not after the maze's flights have been flown."""
    import pytest

    import beesight.sitl.bench.flights as flights
    from beesight.config.errors import ConfigError

    flown = []
    monkeypatch.setattr(flights, "_run_local", lambda jobs, *a: flown.extend(jobs) or [])
    with pytest.raises(ConfigError, match="no built-in world 'doorway'.*maze"):
        run_batch(["maze", "doorway"], ["center_flying"], ["lucas_kanade"], 1, tmp_path)
    assert flown == []


def test_a_mission_script_without_its_world_fails_naming_the_script(tmp_path):
    import pytest

    from beesight.config.errors import ConfigError

    script = tmp_path / "m.py"
    script.write_text("def run(m):\n    return m.fly_to((5.0, 0.0))\n")
    with pytest.raises(ConfigError, match="m.py: key 'WORLD'"):
        run_batch([], ["center_flying"], ["lucas_kanade"], 1, tmp_path, missions=[script])


def test_a_measured_latency_is_calibrated_once_per_sweep(tmp_path, monkeypatch):
    """``compute_latency = "measured"``: timed once before the sweep, and every flight is
    charged that same figure (the flights of a sweep are flown under one condition)."""
    import beesight.sitl.flights.lockstep as lockstep

    calls = []
    real = lockstep.measure_compute_s
    monkeypatch.setattr(
        lockstep, "measure_compute_s", lambda *a, **k: calls.append(1) or real(*a, **k)
    )
    cfg = tmp_path / "measured.toml"
    cfg.write_text('[sitl]\ncompute_latency = "measured"\n')
    rows = run_batch(
        ["straight_corridor"],
        ["center_flying"],
        ["lucas_kanade"],
        2,
        tmp_path / "out",
        duration_s=2.0,
        workers=2,
        config=str(cfg),
        progress=False,
    )
    assert len(calls) == 1, "measured once, in the sweep's own process"
    charged = {r["latency_ms"] for r in rows}
    assert len(rows) == 2 and len(charged) == 1 and charged.pop() > 0.0
