"""Membership functions a model file may name: scikit-fuzzy's, with their parameter rules.

scikit-fuzzy (and the SciPy it pulls in, ~0.4 s) is imported only when a membership is
evaluated, which a board with a cached compiled surface never does at start-up.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MembershipKind:
    name: str  # scikit-fuzzy's function of that name
    n_params: int
    ordered: bool  # parameters must be non-decreasing
    signature: str

    def breakpoints(self, params: tuple[float, ...]) -> tuple[float, ...]:
        """Where the function or its derivative changes form (grid nodes for compiling)."""
        if self.name in ("smf", "zmf"):
            a, b = params
            return (a, (a + b) / 2.0, b)
        if self.name == "pimf":
            a, b, c, d = params
            return (a, (a + b) / 2.0, b, c, (c + d) / 2.0, d)
        if self.name == "gaussmf":
            return (params[0],)
        return params

    def positive_within(self, params: tuple[float, ...], lo: float, hi: float) -> bool:
        """Whether the membership is above zero somewhere in [lo, hi], from its parameters
        (no evaluation, so loading a model needs no scikit-fuzzy)."""
        p = params
        if self.name == "smf":
            return hi > p[0]
        if self.name == "zmf":
            return lo < p[1]
        if self.name == "gaussmf":  # exp(-d^2 / 2 s^2) underflows beyond ~38 sigma
            nearest = min(max(p[0], lo), hi)
            return abs(nearest - p[0]) < 38.0 * p[1]
        first, last = p[0], p[-1]
        peak_lo, peak_hi = (p[1], p[1]) if self.name == "trimf" else (p[1], p[-2])
        open_support = lo < last and hi > first
        return open_support or (lo <= peak_hi and hi >= peak_lo)


MEMBERSHIP_KINDS: dict[str, MembershipKind] = {
    k.name: k
    for k in (
        MembershipKind("smf", 2, True, "[a, b]: 0 below a, rising to 1 at b"),
        MembershipKind("zmf", 2, True, "[a, b]: 1 below a, falling to 0 at b"),
        MembershipKind("pimf", 4, True, "[a, b, c, d]: smf(a, b) then zmf(c, d)"),
        MembershipKind("trimf", 3, True, "[a, b, c]"),
        MembershipKind("trapmf", 4, True, "[a, b, c, d]"),
        MembershipKind("gaussmf", 2, False, "[mean, sigma], sigma > 0"),
    )
}


def evaluate(kind: str, x: np.ndarray, params: tuple[float, ...]) -> np.ndarray:
    function = getattr(importlib.import_module("skfuzzy"), MEMBERSHIP_KINDS[kind].name)
    if kind in ("trimf", "trapmf"):
        return function(x, list(params))
    return function(x, *params)
