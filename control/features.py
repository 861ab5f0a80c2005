"""The flow features a fuzzy model may take as inputs, computed from :class:`RegionFlow`.

All are in the fuzzy universe of the scaled region flow (0-10 per region). ``near_*`` are the
region flows as the reference forward speed would give them (see ``NearnessConfig``).
"""

from __future__ import annotations

from collections.abc import Callable

from beesight.control.config import NearnessConfig
from beesight.vision.types import FUZZY_UNIVERSE_MAX, RegionFlow

FEATURES: dict[str, Callable[[RegionFlow], float]] = {
    "left": lambda rf: rf.left.scaled,
    "middle": lambda rf: rf.middle.scaled,
    "right": lambda rf: rf.right.scaled,
    "L_minus_R": lambda rf: rf.left.scaled - rf.right.scaled,
    "L_plus_R": lambda rf: rf.left.scaled + rf.right.scaled,
}


NEARNESS_FEATURES = {"near_left": "left", "near_middle": "middle", "near_right": "right"}
FEATURE_NAMES = (*FEATURES, *NEARNESS_FEATURES)


def speed_gain(rf: RegionFlow, cfg: NearnessConfig) -> float:
    """The factor that turns this frame's flow into flow at the reference speed."""
    if rf.forward_m_s is None:
        return 1.0
    return cfg.reference_forward_m_s / max(rf.forward_m_s, cfg.min_forward_m_s)


def _near(region: str, cfg: NearnessConfig) -> Callable[[RegionFlow], float]:
    def get(rf: RegionFlow) -> float:
        return min(FUZZY_UNIVERSE_MAX, getattr(rf, region).scaled * speed_gain(rf, cfg))

    return get


def feature_vector(
    names: tuple[str, ...], nearness: NearnessConfig
) -> Callable[[RegionFlow], tuple[float, ...]]:
    """A function giving the named features of a RegionFlow, in order."""
    getters = tuple(
        _near(NEARNESS_FEATURES[n], nearness) if n in NEARNESS_FEATURES else FEATURES[n]
        for n in names
    )
    return lambda rf: tuple(g(rf) for g in getters)
