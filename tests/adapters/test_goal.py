"""A world's goal: a circle, or a finish line across open ground."""

import pytest

from beesight.config.errors import ConfigError
from beesight.sitl.world.model import Goal


def test_a_circle_is_reached_within_its_radius():
    g = Goal((30.0, 0.0), 2.0)
    assert g.reached((29.0, 1.0)) and not g.reached((30.0, 2.5))
    assert g.remaining_m((0.0, 0.0)) == pytest.approx(30.0)


def test_a_gate_is_a_finish_line_square_to_the_start():
    g = Goal((30.0, 0.0), 2.0, gate_half_width_m=4.0, from_ne_m=(0.0, 0.0))
    assert not g.reached((29.9, 0.0))
    assert g.reached((30.0, 3.5)) and g.reached((31.0, -3.9))
    assert not g.reached((30.5, 4.5)), "crossed beside the gate"
    assert g.remaining_m((10.0, 3.0)) == pytest.approx(20.0)
    assert g.remaining_m((35.0, 0.0)) == 0.0
    assert g.gate_ends_ne_m() == ((30.0, 4.0), (30.0, -4.0))
    diagonal = Goal((10.0, 10.0), 1.0, gate_half_width_m=1.0, from_ne_m=(0.0, 0.0))
    assert diagonal.reached((10.5, 10.5)) and not diagonal.reached((9.5, 9.5))


def test_the_open_ground_worlds_have_gates_and_a_bad_one_is_named(tmp_path):
    from beesight.sitl.world.files import load_world

    for name in ("trunks", "head_on", "pillars"):
        assert load_world(name).goal.gate_half_width_m > 0.0
    assert load_world("straight_corridor").goal.gate_half_width_m is None
    bad = tmp_path / "w.toml"
    bad.write_text('name = "w"\n[goal]\ncenter_ne_m = [5.0, 0.0]\ngate_half_width_m = -1.0\n')
    with pytest.raises(ConfigError, match="gate_half_width_m"):
        load_world(str(bad))


def test_a_world_sets_how_long_its_flights_may_take(tmp_path):
    """``[goal] time_limit_s``: the flight's duration when the user gives none (the dynamic
    world's crate must pass before the way is free); the user's duration wins."""
    from beesight.sitl.world.files import load_world
    from beesight.sitl.world.model import DEFAULT_DURATION_S, flight_duration_s

    assert flight_duration_s(load_world("dynamic"), None) == 60.0
    assert flight_duration_s(load_world("pillars"), None) == DEFAULT_DURATION_S
    assert flight_duration_s(load_world("dynamic"), 12.0) == 12.0
    bad = tmp_path / "w.toml"
    bad.write_text('name = "w"\n[goal]\ncenter_ne_m = [5.0, 0.0]\ntime_limit_s = 0\n')
    with pytest.raises(ConfigError, match="time_limit_s") as err:
        load_world(str(bad))
    assert "w.toml" in str(err.value)
