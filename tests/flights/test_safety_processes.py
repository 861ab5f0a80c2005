"""Every fault class, as ``beesight bench safety`` injects it: the SITL and the companion as
separate processes on real sockets, judged from the SITL's own journal (truth trajectory,
every command that reached the autopilot). One row per class, spread over both simulated
autopilots; ``beesight bench safety`` runs every phase on both."""

import pytest

from beesight.sitl.bench.safety import STOP_WITHIN_S, Case, run_case, stop_figures


def _row(tmp_path, case, autopilot):
    row = run_case(case, autopilot, tmp_path)
    assert row.get("error") is None, row
    return row


def _passes(row):
    assert row["verdict"] == "pass", row
    assert row["stop_s"] is not None and row["stop_s"] <= STOP_WITHIN_S, row
    assert row["flown_after_m"] <= 1.0 and row["logs_intact"], row
    assert not row["collided"], row


@pytest.mark.parametrize(
    ("case", "autopilot"),
    [
        (Case("sigterm", "avoid", "signal"), "ardupilot"),
        (Case("sigint", "takeoff", "signal"), "px4"),
        (Case("exception", "avoid", "exception"), "px4"),
        (Case("stall_1s", "avoid", "stall"), "ardupilot"),
        (Case("height_stall", "takeoff", "height_stall"), "px4"),
    ],
    ids=lambda v: v.label if isinstance(v, Case) else v,
)
def test_every_exit_stops_the_vehicle_within_a_second(tmp_path, case, autopilot):
    row = _row(tmp_path, case, autopilot)
    _passes(row)
    # then the stop path handed the vehicle over: ArduCopter BRAKE then LOITER, PX4 Hold
    handover = ["BRAKE", "LOITER"] if autopilot == "ardupilot" else ["LOITER"]
    assert row["modes_after"][: len(handover)] == handover, row


@pytest.mark.parametrize(
    ("case", "autopilot"),
    [
        (Case("pilot_mode", "avoid", "pilot"), "ardupilot"),
        (Case("pilot_mode", "route", "pilot"), "px4"),
        (Case("gcs_guided_after_takeover", "avoid", "gcs_guided"), "ardupilot"),
    ],
    ids=lambda v: v.label if isinstance(v, Case) else v,
)
def test_after_a_pilot_takeover_the_companion_sends_nothing(tmp_path, case, autopilot):
    row = _row(tmp_path, case, autopilot)
    assert row["commands_after_takeover"] == 0, row
    _passes(row)


def test_a_frozen_camera_is_noticed_and_the_vehicle_stops(tmp_path):
    row = _row(tmp_path, Case("frozen_camera", "avoid", "frozen"), "ardupilot")
    assert row["frozen_frames"] > 0, row
    assert row["stop_s"] is not None and row["flown_after_m"] <= 1.5, row


def test_a_camera_at_three_times_the_rate_is_decimated_not_read_as_bursts(tmp_path):
    row = _row(tmp_path, Case("camera_3x", "avoid", "rate3x"), "px4")
    # decimated: more frames skipped than read as bursts (a loaded machine's late loop reads
    # a few bursts of its own; on an idle one there are none to speak of)
    assert row["skipped"] > 0 and row["bursts"] < row["skipped"], row
    _passes(row)


def test_kill9_leaves_only_the_autopilots_own_timeout(tmp_path):
    """Nothing of the companion's can stop the vehicle: ArduCopter flies the last target on
    for GUID_TIMEOUT (3 s); the row says so rather than passing."""
    row = _row(tmp_path, Case("kill9", "avoid", "kill9"), "ardupilot")
    assert row["verdict"] == "shown" and "timeout" in row["note"]
    assert row["stop_s"] is None or row["stop_s"] > 2.0, row


def test_stop_figures_from_a_trajectory():
    rows = [
        {"vn_m_s": v, "ve_m_s": 0.0, "vd_m_s": 0.0, "north_m": n, "east_m": 0.0, "down_m": -1.5}
        for v, n in ((1.0, 0.0), (0.6, 0.1), (0.3, 0.16), (0.05, 0.19), (0.0, 0.19))
    ]
    points = [(100.0 + 0.1 * i, r) for i, r in enumerate(rows)]
    stop_s, flown = stop_figures(points, 100.0, horizontal=False)
    assert stop_s == pytest.approx(0.3) and flown == pytest.approx(0.19)
    never, _ = stop_figures(points[:3], 100.0, horizontal=False)
    assert never is None
