"""Membership functions a model file may name: scikit-fuzzy's, with their parameter rules."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import skfuzzy


@dataclass(frozen=True)
class MembershipKind:
    function: Callable[..., np.ndarray]
    n_params: int
    ordered: bool  # parameters must be non-decreasing
    signature: str

    def breakpoints(self, params: tuple[float, ...]) -> tuple[float, ...]:
        """Where the function or its derivative changes form (grid nodes for compiling)."""
        if self.function in (skfuzzy.smf, skfuzzy.zmf):
            a, b = params
            return (a, (a + b) / 2.0, b)
        if self.function is skfuzzy.pimf:
            a, b, c, d = params
            return (a, (a + b) / 2.0, b, c, (c + d) / 2.0, d)
        if self.function is skfuzzy.gaussmf:
            return (params[0],)
        return params


MEMBERSHIP_KINDS: dict[str, MembershipKind] = {
    "smf": MembershipKind(skfuzzy.smf, 2, True, "[a, b]: 0 below a, rising to 1 at b"),
    "zmf": MembershipKind(skfuzzy.zmf, 2, True, "[a, b]: 1 below a, falling to 0 at b"),
    "pimf": MembershipKind(skfuzzy.pimf, 4, True, "[a, b, c, d]: smf(a, b) then zmf(c, d)"),
    "trimf": MembershipKind(lambda x, p: skfuzzy.trimf(x, p), 3, True, "[a, b, c]"),
    "trapmf": MembershipKind(lambda x, p: skfuzzy.trapmf(x, p), 4, True, "[a, b, c, d]"),
    "gaussmf": MembershipKind(skfuzzy.gaussmf, 2, False, "[mean, sigma], sigma > 0"),
}


def evaluate(kind: str, x: np.ndarray, params: tuple[float, ...]) -> np.ndarray:
    k = MEMBERSHIP_KINDS[kind]
    if kind in ("trimf", "trapmf"):
        return k.function(x, list(params))
    return k.function(x, *params)
