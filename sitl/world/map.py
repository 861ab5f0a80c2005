"""Top-down maps of a world (matplotlib), for previews and flight reports."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from beesight.sitl.world.model import Box, World  # noqa: E402


def _box_corners_en(box: Box, centre_ne: tuple[float, float]) -> list[tuple[float, float]]:
    """Footprint corners as (east, north), the plot's (x, y)."""
    c, s = math.cos(math.radians(box.yaw_deg)), math.sin(math.radians(box.yaw_deg))
    hl, hw = box.size_m[0] / 2, box.size_m[1] / 2
    pts = []
    for i, j in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        n = centre_ne[0] + i * hl * c - j * hw * s
        e = centre_ne[1] + i * hl * s + j * hw * c
        pts.append((e, n))
    return pts


def _colour(world: World, material: str) -> tuple[float, float, float]:
    r, g, b = world.materials[material].color_rgb
    return (r / 255, g / 255, b / 255)


def draw_world(ax, world: World, t_s: float = 0.0, show_motion: bool = True) -> None:
    """Obstacles (moving ones at ``t_s``, their paths dotted), start and goal on ``ax``;
    x is east, y is north, metres."""
    for box in world.boxes:
        ax.add_patch(
            Polygon(
                _box_corners_en(box, box.center_at(t_s)),
                closed=True,
                facecolor=_colour(world, box.material),
                edgecolor="k",
                lw=0.5,
            )
        )
    for cyl in world.cylinders:
        n, e = cyl.center_at(t_s)
        ax.add_patch(
            Circle(
                (e, n), cyl.radius_m, facecolor=_colour(world, cyl.material), edgecolor="k", lw=0.5
            )
        )
    if show_motion:
        for o in world.moving:
            path = [o.center_at(0.25 * k) for k in range(400)]
            ax.plot([p[1] for p in path], [p[0] for p in path], ":", color="tab:purple", lw=1)
    n0, e0, _ = world.start.position_ned_m
    yaw = math.radians(world.start.yaw_deg)
    ax.plot(e0, n0, "o", color="tab:green", ms=7, label="start")
    ax.arrow(e0, n0, 1.2 * math.sin(yaw), 1.2 * math.cos(yaw), width=0.08, color="tab:green")
    if world.goal is not None and world.goal.gate_half_width_m is not None:
        (n1, e1), (n2, e2) = world.goal.gate_ends_ne_m()
        ax.plot([e1, e2], [n1, n2], "--", color="tab:red", lw=1.5, label="goal (finish line)")
    elif world.goal is not None:
        gn, ge = world.goal.center_ne_m
        ax.add_patch(
            Circle(
                (ge, gn),
                world.goal.radius_m,
                fill=False,
                ls="--",
                edgecolor="tab:red",
                lw=1.5,
                label="goal",
            )
        )
    (nmin, nmax), (emin, emax) = world.extent_ne_m
    ax.set_xlim(emin, emax)
    ax.set_ylim(nmin, nmax)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.grid(True, lw=0.3, alpha=0.5)


def save_world_map(world: World, path: str, title: str | None = None, t_s: float = 0.0) -> None:
    (nmin, nmax), (emin, emax) = world.extent_ne_m
    aspect = (nmax - nmin) / max(1e-6, emax - emin)
    fig, ax = plt.subplots(figsize=(6, max(3.0, min(12.0, 6 * aspect))), dpi=110)
    draw_world(ax, world, t_s)
    ax.set_title(title or f"{world.name}: {world.description}", fontsize=9)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
