"""Fuzzy model files: variables, terms and readable rules, parsed with clear errors.

A model file (``config/models/NAME.toml``) declares input variables (named after the flow
features of :mod:`control.features`), the outputs ``angle`` and/or ``speed``, their terms as
scikit-fuzzy membership functions, and rules such as

    "left is high and right is not_high -> angle is turn_right"

Antecedents are clauses ``VAR is [not] TERM`` joined by ``and`` (binds tighter) and ``or``;
consequents are ``OUTPUT is TERM``, several separated by commas.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from beesight.config.errors import ConfigError
from beesight.config.schema import CONFIG_DIR, read_toml
from beesight.control.features import FEATURE_NAMES
from beesight.control.membership import MEMBERSHIP_KINDS, evaluate

MODELS_DIR = CONFIG_DIR / "models"
OUTPUT_NAMES = ("angle", "speed")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Term:
    name: str
    mf: str
    params: tuple[float, ...]

    def membership(self, x: np.ndarray) -> np.ndarray:
        return evaluate(self.mf, np.asarray(x, dtype=np.float64), self.params)

    def breakpoints(self) -> tuple[float, ...]:
        return MEMBERSHIP_KINDS[self.mf].breakpoints(self.params)


@dataclass(frozen=True)
class Variable:
    """A fuzzy variable on ``universe`` sampled every ``step`` (scikit-fuzzy's discrete
    universe). ``default`` (outputs only) is used where no rule fires; None means "the
    controller's cruise value" for ``speed``."""

    name: str
    universe: tuple[float, float]
    step: float
    terms: tuple[Term, ...]
    default: float | None = None

    def samples(self) -> np.ndarray:
        lo, hi = self.universe
        n = int(round((hi - lo) / self.step)) + 1
        return np.linspace(lo, hi, n)

    def term(self, name: str) -> Term:
        for t in self.terms:
            if t.name == name:
                return t
        raise KeyError(name)


@dataclass(frozen=True)
class Clause:
    variable: str
    term: str
    negated: bool = False


@dataclass(frozen=True)
class Rule:
    """``any_of`` is an OR of AND-groups of clauses; ``then`` pairs (output, term)."""

    any_of: tuple[tuple[Clause, ...], ...]
    then: tuple[tuple[str, str], ...]
    text: str


@dataclass(frozen=True)
class FuzzyModel:
    name: str
    description: str
    inputs: tuple[Variable, ...]
    outputs: tuple[Variable, ...]
    rules: tuple[Rule, ...]
    source: str

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.inputs)

    def output(self, name: str) -> Variable | None:
        for v in self.outputs:
            if v.name == name:
                return v
        return None


def _err(reason: str, key: str, source: str) -> ConfigError:
    return ConfigError(reason, key=key, source=source)


def _number_pair(value: Any, key: str, source: str) -> tuple[float, float]:
    ok = (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    )
    if not ok or not all(math.isfinite(v) for v in value):
        raise _err(f"must be [low, high], two finite numbers; got {value!r}", key, source)
    lo, hi = float(value[0]), float(value[1])
    if not lo < hi:
        raise _err(f"empty universe: low must be < high; got {value!r}", key, source)
    return lo, hi


def _check_keys(table: Any, allowed: set[str], key: str, source: str) -> dict:
    if not isinstance(table, dict):
        raise _err(f"must be a table; got {table!r}", key, source)
    for k in table:
        if k not in allowed:
            where = f"{key}.{k}" if key else k
            raise _err(f"unknown key; allowed here: {', '.join(sorted(allowed))}", where, source)
    return table


def _parse_term(name: str, spec: Any, universe: tuple[float, float], key: str, source: str) -> Term:
    spec = _check_keys(spec, {"mf", "params"}, key, source)
    mf = spec.get("mf")
    if mf not in MEMBERSHIP_KINDS:
        raise _err(
            f"mf must be one of {', '.join(MEMBERSHIP_KINDS)}; got {mf!r}", f"{key}.mf", source
        )
    kind = MEMBERSHIP_KINDS[mf]
    params = spec.get("params")
    ok = (
        isinstance(params, list)
        and len(params) == kind.n_params
        and all(isinstance(p, int | float) and not isinstance(p, bool) for p in params)
        and all(math.isfinite(p) for p in params)
    )
    if not ok:
        raise _err(
            f"{mf} takes {kind.n_params} finite numbers {kind.signature}; got {params!r}",
            f"{key}.params",
            source,
        )
    params_t = tuple(float(p) for p in params)
    if mf in ("smf", "zmf") and not params_t[0] < params_t[1]:
        raise _err(
            f"{mf} parameters out of order: need a < b; got {list(params_t)}",
            f"{key}.params",
            source,
        )
    if kind.ordered and any(b < a for a, b in zip(params_t, params_t[1:], strict=False)):
        raise _err(
            f"{mf} parameters out of order: need non-decreasing; got {list(params_t)}",
            f"{key}.params",
            source,
        )
    if mf == "gaussmf" and params_t[1] <= 0:
        raise _err(f"gaussmf sigma must be > 0; got {params_t[1]}", f"{key}.params", source)
    term = Term(name, mf, params_t)
    lo, hi = universe
    if not kind.positive_within(params_t, lo, hi):
        raise _err("membership is zero over the whole universe", key, source)
    return term


def _parse_variable(name: str, spec: Any, key: str, source: str, *, output: bool) -> Variable:
    allowed = {"universe", "step", "terms"} | ({"default"} if output else set())
    spec = _check_keys(spec, allowed, key, source)
    if "universe" not in spec:
        raise _err("missing; give [low, high]", f"{key}.universe", source)
    universe = _number_pair(spec["universe"], f"{key}.universe", source)
    width = universe[1] - universe[0]
    step = spec.get("step", width / 200.0)
    if isinstance(step, bool) or not isinstance(step, int | float) or not 0 < step <= width / 4:
        raise _err(f"must be a number in (0, {width / 4:g}]; got {step!r}", f"{key}.step", source)
    terms_spec = _check_keys(
        spec.get("terms", {}), set(spec.get("terms", {})), f"{key}.terms", source
    )
    if not terms_spec:
        raise _err("needs at least one term", f"{key}.terms", source)
    terms = []
    for tname, tspec in terms_spec.items():
        if not _NAME.match(tname):
            raise _err("term names are identifiers", f"{key}.terms.{tname}", source)
        terms.append(_parse_term(tname, tspec, universe, f"{key}.terms.{tname}", source))
    default = spec.get("default")
    if default is not None:
        if isinstance(default, bool) or not isinstance(default, int | float):
            raise _err(f"must be a number; got {default!r}", f"{key}.default", source)
        if not universe[0] <= default <= universe[1]:
            raise _err(
                f"must lie in the universe {list(universe)}; got {default}",
                f"{key}.default",
                source,
            )
        default = float(default)
    elif output and name == "angle":
        default = 0.0
    return Variable(name, universe, float(step), tuple(terms), default)


def _parse_clause(text: str, inputs: dict[str, Variable], key: str, source: str) -> Clause:
    words = text.split()
    negated = len(words) == 4 and words[2] == "not"
    if negated:
        words = [words[0], words[1], words[3]]
    if len(words) != 3 or words[1] != "is":
        raise _err(f"cannot read clause {text!r}; write 'VARIABLE is [not] TERM'", key, source)
    var, term = words[0], words[2]
    if var not in inputs:
        raise _err(f"unknown input variable {var!r}; inputs: {', '.join(inputs)}", key, source)
    names = [t.name for t in inputs[var].terms]
    if term not in names:
        raise _err(f"unknown term {term!r} of {var!r}; terms: {', '.join(names)}", key, source)
    return Clause(var, term, negated)


def parse_rule(
    text: str, inputs: dict[str, Variable], outputs: dict[str, Variable], key: str, source: str
) -> Rule:
    if not isinstance(text, str) or text.count("->") != 1:
        raise _err(f"a rule reads 'CONDITION -> OUTPUT is TERM'; got {text!r}", key, source)
    if "(" in text or ")" in text:
        raise _err("parentheses are not supported; 'and' binds tighter than 'or'", key, source)
    lhs, rhs = (s.strip() for s in text.split("->"))
    if lhs.startswith("if "):
        lhs = lhs[3:]
    groups = []
    for group in re.split(r"\s+or\s+", lhs):
        clauses = tuple(
            _parse_clause(c, inputs, key, source) for c in re.split(r"\s+and\s+", group)
        )
        groups.append(clauses)
    then = []
    for cons in rhs.split(","):
        words = cons.split()
        if len(words) != 3 or words[1] != "is":
            raise _err(
                f"cannot read consequent {cons.strip()!r}; write 'OUTPUT is TERM'", key, source
            )
        out, term = words[0], words[2]
        if out not in outputs:
            raise _err(
                f"unknown output variable {out!r}; outputs: {', '.join(outputs)}", key, source
            )
        names = [t.name for t in outputs[out].terms]
        if term not in names:
            raise _err(f"unknown term {term!r} of {out!r}; terms: {', '.join(names)}", key, source)
        then.append((out, term))
    return Rule(tuple(groups), tuple(then), text)


def parse_model(table: dict, source: str) -> FuzzyModel:
    table = _check_keys(table, {"name", "description", "inputs", "outputs", "rules"}, "", source)
    name = table.get("name")
    if not isinstance(name, str) or not _NAME.match(name):
        raise _err(f"must be an identifier; got {name!r}", "name", source)
    inputs_spec = _check_keys(table.get("inputs", {}), set(FEATURE_NAMES), "inputs", source)
    if not inputs_spec:
        choices = ", ".join(FEATURE_NAMES)
        raise _err(f"needs at least one input; choose from {choices}", "inputs", source)
    outputs_spec = _check_keys(table.get("outputs", {}), set(OUTPUT_NAMES), "outputs", source)
    if "angle" not in outputs_spec:
        raise _err("a model must define the output 'angle'", "outputs", source)
    inputs = {
        n: _parse_variable(n, s, f"inputs.{n}", source, output=False)
        for n, s in inputs_spec.items()
    }
    outputs = {
        n: _parse_variable(n, s, f"outputs.{n}", source, output=True)
        for n, s in outputs_spec.items()
    }
    rules_spec = table.get("rules")
    if not isinstance(rules_spec, list) or not rules_spec:
        raise _err("must be a non-empty list of rule strings", "rules", source)
    rules = tuple(
        parse_rule(r, inputs, outputs, f"rules[{i}]", source) for i, r in enumerate(rules_spec)
    )
    for out in outputs:
        if not any(o == out for r in rules for o, _ in r.then):
            raise _err(f"no rule concludes anything about {out!r}", "rules", source)
    description = table.get("description", "")
    if not isinstance(description, str):
        raise _err("must be a string", "description", source)
    return FuzzyModel(
        name, description, tuple(inputs.values()), tuple(outputs.values()), rules, source
    )


def model_path(name_or_path: str) -> Path:
    """``config/models/NAME.toml`` for a bare name, else the path as given."""
    if _NAME.match(name_or_path):
        return MODELS_DIR / f"{name_or_path}.toml"
    return Path(name_or_path)


def load_model(name_or_path: str) -> FuzzyModel:
    """Parse a model by name (``config/models/NAME.toml``) or path."""
    path = model_path(name_or_path)
    return parse_model(read_toml(path), str(path))
