"""Exact evaluation of a fuzzy model with scikit-fuzzy's ControlSystemSimulation.

Mamdani inference as scikit-fuzzy does it: AND = min, OR = max, NOT = 1 - mu, implication by
clipping, aggregation by max, centroid defuzzification. About 100 us per evaluation: the
reference, not the per-frame path (see :mod:`control.compiled`).
"""

from __future__ import annotations

import numpy as np
from skfuzzy import control as ctrl
from skfuzzy.control.controlsystem import EmptyMembershipError

from beesight.control.model import FuzzyModel, Rule
from beesight.control.outputs import resolve_outputs
from beesight.control.types import FuzzyOutput


def _antecedent(rule: Rule, inputs: dict[str, ctrl.Antecedent]):
    expr = None
    for group in rule.any_of:
        conj = None
        for clause in group:
            term = inputs[clause.variable][clause.term]
            term = ~term if clause.negated else term
            conj = term if conj is None else conj & term
        expr = conj if expr is None else expr | conj
    return expr


class ExactModel:
    """A model evaluated with scikit-fuzzy; ``evaluate(values)`` takes the model's inputs in
    the order of ``model.input_names``."""

    def __init__(self, model: FuzzyModel, cruise_speed: float) -> None:
        self.model = model
        self.cruise_speed = cruise_speed
        inputs = {}
        for var in model.inputs:
            a = ctrl.Antecedent(var.samples(), var.name)
            for t in var.terms:
                a[t.name] = t.membership(a.universe)
            inputs[var.name] = a
        outputs = {}
        for var in model.outputs:
            c = ctrl.Consequent(var.samples(), var.name, defuzzify_method="centroid")
            for t in var.terms:
                c[t.name] = t.membership(c.universe)
            outputs[var.name] = c
        rules = [
            ctrl.Rule(_antecedent(r, inputs), [outputs[o][t] for o, t in r.then], label=f"r{i}")
            for i, r in enumerate(model.rules)
        ]
        self._system = ctrl.ControlSystem(rules)
        self._sim = ctrl.ControlSystemSimulation(self._system, cache=False)
        self._names = model.input_names
        self._bounds = [var.universe for var in model.inputs]

    def raw(self, values: tuple[float, ...]) -> dict[str, float | None]:
        """Crisp outputs, None where no rule fired."""
        sim = self._sim
        for name, v, (lo, hi) in zip(self._names, values, self._bounds, strict=True):
            sim.input[name] = min(hi, max(lo, float(v)))
        try:
            sim.compute()
            out = dict(sim.output)
        except EmptyMembershipError:
            out = {}
        return {o.name: (float(out[o.name]) if o.name in out else None) for o in self.model.outputs}

    def evaluate(self, values: tuple[float, ...]) -> FuzzyOutput:
        return resolve_outputs(self.model, self.raw(values), self.cruise_speed)

    def evaluate_many(self, values: np.ndarray) -> dict[str, np.ndarray]:
        """(N, n_inputs) -> per output (N,) raw values, NaN where no rule fired."""
        result = {o.name: np.empty(len(values)) for o in self.model.outputs}
        for i, row in enumerate(values):
            raw = self.raw(tuple(row))
            for name, v in raw.items():
                result[name][i] = np.nan if v is None else v
        return result
