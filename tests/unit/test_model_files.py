"""Bad model files give clear errors naming the file and the key."""

import pytest

from beesight.config.errors import ConfigError
from beesight.control.model import load_model, parse_model

GOOD = {
    "name": "m",
    "rules": ["left is high -> angle is right"],
    "inputs": {
        "left": {"universe": [0.0, 10.0], "terms": {"high": {"mf": "smf", "params": [3.0, 7.0]}}}
    },
    "outputs": {
        "angle": {"universe": [-1.0, 1.0], "terms": {"right": {"mf": "smf", "params": [0.0, 1.0]}}}
    },
}


def _bad(path, value, key=None):
    import copy

    table = copy.deepcopy(GOOD)
    *parents, last = path
    node = table
    for p in parents:
        node = node[p]
    if value is KeyError:
        del node[last]
    else:
        node[last] = value
    return table


def test_good_model_parses():
    m = parse_model(GOOD, "m.toml")
    assert m.input_names == ("left",) and m.rules[0].then == (("angle", "right"),)


@pytest.mark.parametrize(
    ("path", "value", "key", "message"),
    [
        (
            ("rules",),
            ["left is hihg -> angle is right"],
            "rules[0]",
            "unknown term 'hihg' of 'left'; terms: high",
        ),
        (("rules",), ["lft is high -> angle is right"], "rules[0]", "unknown input variable 'lft'"),
        (
            ("rules",),
            ["left is high -> angel is right"],
            "rules[0]",
            "unknown output variable 'angel'",
        ),
        (("rules",), ["left is high then angle is right"], "rules[0]", "CONDITION -> OUTPUT"),
        (("rules",), ["left high -> angle is right"], "rules[0]", "VARIABLE is [not] TERM"),
        (("rules",), ["(left is high) -> angle is right"], "rules[0]", "parentheses"),
        (("rules",), [], "rules", "non-empty"),
        (
            ("inputs", "left", "terms", "high", "params"),
            [7.0, 3.0],
            "inputs.left.terms.high.params",
            "out of order",
        ),
        (
            ("inputs", "left", "terms", "high", "params"),
            [3.0],
            "inputs.left.terms.high.params",
            "smf takes 2 finite numbers",
        ),
        (
            ("inputs", "left", "terms", "high", "mf"),
            "sigmoid",
            "inputs.left.terms.high.mf",
            "mf must be one of smf, zmf",
        ),
        (("inputs", "left", "universe"), [5.0, 5.0], "inputs.left.universe", "empty universe"),
        (("inputs", "left", "universe"), [0.0], "inputs.left.universe", "[low, high]"),
        (("inputs", "left", "colour"), "red", "inputs.left.colour", "unknown key"),
        (("inputs", "speedy"), {"universe": [0, 1]}, "inputs.speedy", "unknown key"),
        (("outputs", "angle", "default"), 5.0, "outputs.angle.default", "must lie in"),
        (("outputs", "angle"), KeyError, "outputs", "must define the output 'angle'"),
        (
            ("inputs", "left", "terms", "high", "params"),
            [20.0, 30.0],
            "inputs.left.terms.high",
            "zero over the whole universe",
        ),
    ],
)
def test_bad_model_is_refused_with_file_and_key(path, value, key, message):
    with pytest.raises(ConfigError) as err:
        parse_model(_bad(path, value), "bad_model.toml")
    msg = str(err.value)
    assert "bad_model.toml" in msg and f"'{key}'" in msg and message in msg, msg


def test_not_and_or_are_understood():
    table = _bad(
        ("rules",), ["left is not high or left is high and left is high -> angle is right"]
    )
    rule = parse_model(table, "m.toml").rules[0]
    assert len(rule.any_of) == 2 and rule.any_of[0][0].negated


def test_unknown_model_name_names_the_missing_file():
    with pytest.raises(ConfigError, match="no_such_model.toml: file not found"):
        load_model("no_such_model")
