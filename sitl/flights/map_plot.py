"""The flight report's top-down view of the companion's obstacle map (``map.npz``, see
companion.map_log): what it had seen, the surfaces it held, where movers' lanes were, with the
world's true outline, the path and the collision over it."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from beesight.companion.map_log import replay  # noqa: E402
from beesight.control.obstacle_map import CELL_M, HALF_CELLS  # noqa: E402
from beesight.sitl.flights.records import FlightResult  # noqa: E402
from beesight.sitl.world.map import draw_world  # noqa: E402
from beesight.sitl.world.model import World  # noqa: E402


def _local_offset(result: FlightResult, rows: list[dict]) -> tuple[float, float]:
    """World minus the autopilot's local frame, from the truth at the logged frames' times."""
    if not result.samples:
        return 0.0, 0.0
    t = np.array([s.t_s for s in result.samples])
    pos = np.array([s.pos[:2] for s in result.samples])
    d = []
    for r in rows[:: max(1, len(rows) // 50)]:
        k = int(np.clip(np.searchsorted(t, r["time_s"]), 0, t.size - 1))
        d.append(pos[k] - (r["north_m"], r["east_m"]))
    off = np.median(np.array(d), axis=0)
    return float(off[0]), float(off[1])


def write_map_plot(world: World, result: FlightResult, map_path: Path, out: Path) -> bool:
    """Draw the map as it ended (every cell ever in a lane shown too) to ``out``; False
    when the run logged no map."""
    if not map_path.is_file():
        return False
    rows, ever_lane, final, origin = [], None, None, (0.0, 0.0)
    for row, state in replay(map_path):
        rows.append(row)
        if row["reset"] or ever_lane is None or (row["origin_n_m"], row["origin_e_m"]) != origin:
            ever_lane = np.zeros(state.shape, bool)  # cells move with the origin
            origin = (row["origin_n_m"], row["origin_e_m"])
        ever_lane |= (state & 4) > 0
        final = state
    if final is None:
        return False
    on, oe = _local_offset(result, rows)
    n0 = origin[0] + on - HALF_CELLS * CELL_M
    e0 = origin[1] + oe - HALF_CELLS * CELL_M
    img = np.full((*final.shape, 3), 0.82)  # never seen: grey
    img[(final & 1) > 0] = (1.0, 1.0, 1.0)
    img[ever_lane] = (1.0, 0.8, 0.5)
    img[(final & 4) > 0] = (1.0, 0.55, 0.1)
    img[(final & 2) > 0] = (0.1, 0.1, 0.1)
    span = final.shape[0] * CELL_M
    fig, ax = plt.subplots(figsize=(6, 6), dpi=110)
    ax.imshow(img, origin="lower", extent=(e0, e0 + span, n0, n0 + span), interpolation="nearest")
    draw_world(ax, world, result.samples[-1].t_s if result.samples else 0.0)
    for patch in ax.patches:  # the world's truth as outlines over what the map held
        patch.set_facecolor("none")
        patch.set_edgecolor("tab:green")
    if result.samples:
        pos = np.array([s.pos for s in result.samples])
        ax.plot(pos[:, 1], pos[:, 0], color="tab:blue", lw=1.2, label="path (truth)")
    m = result.metrics
    if m.collision_ne_m is not None:
        ax.plot(m.collision_ne_m[1], m.collision_ne_m[0], "rx", ms=12, mew=3, label="collision")
    ax.set_xlim(e0, e0 + span)
    ax.set_ylim(n0, n0 + span)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(
        "obstacle map at the end: black occupied, white seen, grey never seen, orange lanes",
        fontsize=8,
    )
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return True
