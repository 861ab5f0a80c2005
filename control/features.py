"""The flow features a fuzzy model may take as inputs, computed from :class:`RegionFlow`.

All are in the fuzzy universe of the scaled region flow (0-10 per region).
"""

from __future__ import annotations

from collections.abc import Callable

from vision.types import RegionFlow

FEATURES: dict[str, Callable[[RegionFlow], float]] = {
    "left": lambda rf: rf.left.scaled,
    "middle": lambda rf: rf.middle.scaled,
    "right": lambda rf: rf.right.scaled,
    "L_minus_R": lambda rf: rf.left.scaled - rf.right.scaled,
    "L_plus_R": lambda rf: rf.left.scaled + rf.right.scaled,
}


def feature_vector(names: tuple[str, ...]) -> Callable[[RegionFlow], tuple[float, ...]]:
    """A function giving the named features of a RegionFlow, in order."""
    getters = tuple(FEATURES[n] for n in names)
    return lambda rf: tuple(g(rf) for g in getters)
