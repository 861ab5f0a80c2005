"""Flight metrics from a trajectory: pure functions of recorded samples."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from sitl.geometry import WorldGeometry

PROBE_RANGE_M = 5.0


def free_distance_m(
    geometry: WorldGeometry, origin_ned, direction_ne, t_s: float, max_m: float = PROBE_RANGE_M
) -> float:
    """Distance along a horizontal ray to the first obstacle (sphere tracing on the SDF)."""
    n0, e0, d0 = origin_ned
    dn, de = direction_ne
    s = 0.0
    for _ in range(64):
        d = geometry.distance_m((n0 + s * dn, e0 + s * de, d0), t_s)
        if d < 0.02:
            return s
        s += d
        if s >= max_m:
            return math.inf
    return math.inf


@dataclass(frozen=True)
class FlightMetrics:
    exit_reason: str
    collided: bool
    collision_t_s: float | None
    collision_with: str
    collision_ne_m: tuple[float, float] | None
    min_clearance_m: float
    goal_reached: bool
    progress_fraction: float
    flight_time_s: float
    path_length_m: float
    mean_speed_m_s: float
    max_speed_m_s: float
    centring_error_m: float | None
    lateral_effort_m_s: float
    needless_sidesteps: int
    real_time_factor: float

    def as_dict(self) -> dict:
        d = asdict(self)
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}


def count_sidesteps(
    right_cmd: np.ndarray, clearance: np.ndarray, threshold_m_s: float = 0.3, clear_m: float = 1.5
) -> int:
    """Sidestep commands (|right| above ``threshold``) begun while nothing was within
    ``clear_m``: moves the paper's 'turn at threshold' was made to avoid."""
    active = np.abs(right_cmd) > threshold_m_s
    starts = np.flatnonzero(active[1:] & ~active[:-1]) + 1
    if active.size and active[0]:
        starts = np.concatenate([[0], starts])
    return int(sum(clearance[i] > clear_m for i in starts))
