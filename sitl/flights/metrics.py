"""Flight metrics from a trajectory: pure functions of recorded samples."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from beesight.sitl.world.geometry import WorldGeometry

PROBE_RANGE_M = 5.0


def free_distance_m(
    geometry: WorldGeometry, origin_ned, direction_ne, t_s: float, max_m: float = PROBE_RANGE_M
) -> float:
    """Distance along a horizontal ray to the first obstacle, inf beyond ``max_m``."""
    s = geometry.ray_m(origin_ned, direction_ne, t_s)
    return s if s < max_m else math.inf


@dataclass(frozen=True)
class FlightMetrics:
    """One flight's figures, whatever flew it (lockstep, processes, real firmware): the
    SITL's truth and, where the companion ran as its own process, its own figures. A figure
    a kind of flight cannot give is None. ``collision_t_s`` is on the truth's clock (from the
    start of avoidance in lockstep, of the SITL in a process run)."""

    exit_reason: str
    collided: bool
    collision_t_s: float | None
    collision_with: str
    collision_ne_m: tuple[float, float] | None
    min_clearance_m: float | None
    goal_reached: bool
    progress_fraction: float | None
    flight_time_s: float | None
    path_length_m: float | None
    mean_speed_m_s: float
    max_speed_m_s: float
    centring_error_m: float | None
    lateral_effort_m_s: float | None
    needless_sidesteps: int | None
    real_time_factor: float | None
    collisions: int = 0  # how many (the first is described above)
    companion_exit_reason: str | None = None  # a process run: why the companion's loop ended
    latency_ms_median: float | None = None
    latency_ms_p99: float | None = None
    companion_rss_mb_peak: float | None = None
    firmware: str | None = None  # real firmware in the loop: which, and whether it landed
    landed: bool | None = None

    def as_dict(self) -> dict:
        d = asdict(self)
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}


CENTRE_FRACTION = 0.25  # within this share of the half free width of the middle: centred
AHEAD_CLEAR_M = 3.0  # nothing nearer ahead: no frontal reason to sidestep


def count_sidesteps(right_cmd: np.ndarray, free_m: np.ndarray, threshold_m_s: float = 0.3) -> int:
    """Sidesteps (|right| above ``threshold``) begun while the vehicle was centred in the
    free width across it and nothing was within ``AHEAD_CLEAR_M`` ahead: swerves nothing
    asked for. ``free_m`` (N, 3): free distance left, right and ahead at each frame (inf past
    the probe's range, read as the range). Relative to the free width, so it can fail in a 3 m
    corridor, where no point is 1.5 m from both walls."""
    active = np.abs(right_cmd) > threshold_m_s
    starts = np.flatnonzero(active[1:] & ~active[:-1]) + 1
    if active.size and active[0]:
        starts = np.concatenate([[0], starts])
    free = np.minimum(np.asarray(free_m, float), PROBE_RANGE_M)
    count = 0
    for i in starts:
        left, right, ahead = free[i]
        centred = abs(left - right) / 2.0 <= CENTRE_FRACTION * (left + right) / 2.0
        count += bool(centred and ahead > AHEAD_CLEAR_M)
    return count
