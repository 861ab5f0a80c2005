"""The paper's three fuzzy models: rule behaviour, exact reference values, compiled accuracy."""

import numpy as np
import pytest

from beesight.control.compiled import CompiledModel
from beesight.control.exact import ExactModel
from beesight.control.model import MODELS_DIR, load_model

MODELS = ("center_flying", "center_flying_speed", "turn_at_threshold")
CRUISE = 0.6


@pytest.fixture(scope="module")
def models():
    out = {}
    for name in MODELS:
        m = load_model(name)
        out[name] = (m, ExactModel(m, CRUISE), CompiledModel(m, CRUISE))
    return out


def _inputs(model, left, right):
    values = {"left": left, "right": right, "L_minus_R": left - right, "L_plus_R": left + right}
    values |= {"near_left": left, "near_right": right}  # at the reference speed
    return tuple(values[n] for n in model.input_names)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("path", ["exact", "compiled"])
def test_more_flow_on_the_left_moves_right_and_mirror(models, name, path):
    model, exact, compiled = models[name]
    ev = exact if path == "exact" else compiled
    assert ev.evaluate(_inputs(model, 9.0, 1.0)).angle > 0.2
    assert ev.evaluate(_inputs(model, 1.0, 9.0)).angle < -0.2
    a = ev.evaluate(_inputs(model, 8.0, 2.0)).angle
    b = ev.evaluate(_inputs(model, 2.0, 8.0)).angle
    assert a == pytest.approx(-b, abs=1e-6), "mirror symmetric"


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("level", [0.0, 2.0, 5.0, 9.0])
def test_symmetric_inputs_give_no_sidestep(models, name, level):
    model, exact, compiled = models[name]
    for ev in (exact, compiled):
        assert ev.evaluate(_inputs(model, level, level)).angle == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("name", ["center_flying_speed", "turn_at_threshold"])
def test_both_high_is_slow_both_low_is_fast(models, name):
    model, exact, compiled = models[name]
    for ev in (exact, compiled):
        slow = ev.evaluate(_inputs(model, 9.0, 9.0)).speed
        fast = ev.evaluate(_inputs(model, 0.5, 0.5)).speed
        assert slow < 0.3 < 0.7 < fast


def test_center_flying_speed_slows_as_total_flow_grows(models):
    model, exact, _ = models["center_flying_speed"]
    speeds = [exact.evaluate(_inputs(model, s, s)).speed for s in (1.0, 3.0, 5.0, 7.0)]
    assert speeds == sorted(speeds, reverse=True)


def test_center_flying_has_no_speed_output_and_cruises(models):
    model, exact, compiled = models["center_flying"]
    for ev in (exact, compiled):
        out = ev.evaluate((3.0,))
        assert out.speed == CRUISE and not out.speed_fired and out.angle_fired


def test_turn_at_threshold_one_side_high_fires_no_speed_rule(models):
    model, exact, compiled = models["turn_at_threshold"]
    for ev in (exact, compiled):
        out = ev.evaluate((9.0, 1.0))
        assert not out.speed_fired and out.speed == CRUISE
        assert out.angle_fired and out.angle > 0.3
        calm = ev.evaluate((1.0, 1.0))
        assert not calm.angle_fired and calm.angle == 0.0 and calm.speed_fired
        # neither side high nor low enough for a turn: a sidestep only past the threshold
        assert ev.evaluate((2.5, 0.0)).angle == 0.0


# Reference values derived by hand from the model files, independently of both code paths.
# S(x) = smf on [0, 1]: its centroid is 17/24 = 0.70833 (area 1/2, moment 17/48), so a fully
# fired turn_right (smf(0, 1) on [-1, 1]) gives +0.70833, turn_left -0.70833, a fully fired
# slow (zmf(0, 0.5)) 0.5 * 7/24 = 0.14583 and fast (smf(0.5, 1)) 0.5 + 0.5 * 17/24 = 0.85417.
# turn_at_threshold at (5.5, 0): high(5.5) = smf(5.5; 4, 7) = 0.5 (its midpoint), so
# turn_right is clipped at 0.5:
# area 1/12 + 1/4 = 1/3, moment 1/32 + 3/16 = 7/32, centroid 21/32 = 0.65625; fast is clipped
# at 0.5 too: area 1/6, moment 0.138021, centroid 0.828125.
REFERENCE = {
    ("center_flying", (-10.0,)): {"angle": -17 / 24},
    ("center_flying", (6.0,)): {"angle": 17 / 24},
    ("center_flying", (0.0,)): {"angle": 0.0},
    ("center_flying_speed", (0.0, 0.0)): {"angle": 0.0, "speed": 0.5 + 0.5 * 17 / 24},
    ("center_flying_speed", (0.0, 20.0)): {"angle": 0.0, "speed": 0.5 * 7 / 24},
    ("turn_at_threshold", (8.0, 1.0)): {"angle": 17 / 24, "speed": None},
    ("turn_at_threshold", (8.0, 8.0)): {"angle": None, "speed": 0.5 * 7 / 24},
    ("turn_at_threshold", (1.0, 1.0)): {"angle": None, "speed": 0.5 + 0.5 * 17 / 24},
    ("turn_at_threshold", (5.5, 0.0)): {"angle": 21 / 32, "speed": 0.828125},
}


@pytest.mark.parametrize(("key", "expected"), list(REFERENCE.items()), ids=lambda v: str(v))
def test_exact_reference_values(models, key, expected):
    name, values = key
    _, exact, compiled = models[name]
    for ev in (exact, compiled):
        raw = ev.raw(values)
        for out, value in expected.items():
            if value is None:
                assert raw[out] is None, f"{out} should fire no rule"
            else:
                assert raw[out] == pytest.approx(value, abs=2e-3)


@pytest.mark.parametrize("name", MODELS)
def test_compiled_matches_exact_on_a_dense_random_sample(models, name):
    model, exact, compiled = models[name]
    rng = np.random.default_rng(2026)
    lo = np.array([v.universe[0] for v in model.inputs])
    hi = np.array([v.universe[1] for v in model.inputs])
    x = lo + rng.random((1500, len(lo))) * (hi - lo)
    # plus points just either side of every breakpoint, where rules start or stop firing
    edge = lo + rng.random((500, len(lo))) * (hi - lo)
    for k, var in enumerate(model.inputs):
        bps = np.array(sorted({b for t in var.terms for b in t.breakpoints()}))
        rows = rng.random(500) < 0.5
        edge[rows, k] = rng.choice(bps, rows.sum()) + rng.uniform(-0.05, 0.05, rows.sum())
    x = np.vstack([x, np.clip(edge, lo, hi)])
    e, c = exact.evaluate_many(x), compiled.evaluate_many(x)
    for out in model.outputs:
        np.testing.assert_array_equal(
            np.isnan(e[out.name]), np.isnan(c[out.name]), err_msg=f"{out.name}: firing differs"
        )
        ok = ~np.isnan(e[out.name])
        err = np.abs(e[out.name][ok] - c[out.name][ok]).max()
        assert err <= 0.005 * (out.universe[1] - out.universe[0]), f"{out.name}: {err}"


@pytest.mark.parametrize("name", MODELS)
def test_every_grid_input_yields_an_output(models, name):
    model, _, compiled = models[name]
    axes = [v.samples() for v in model.inputs]
    grid = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
    for row in grid[:: max(1, len(grid) // 3000)]:
        out = compiled.evaluate(tuple(row))
        assert np.isfinite(out.angle) and np.isfinite(out.speed)
        assert -1.0 <= out.angle <= 1.0 and 0.0 <= out.speed <= 1.0


def test_inputs_outside_the_universe_are_clipped(models):
    model, exact, compiled = models["center_flying"]
    assert compiled.evaluate((50.0,)).angle == pytest.approx(
        exact.evaluate((10.0,)).angle, abs=1e-3
    )


def test_model_files_say_they_follow_the_text_not_the_printed_rules():
    text = (MODELS_DIR / "center_flying_speed.toml").read_text()
    assert "high total flow -> slow" in text
