"""``beesight bench render``: median ms per frame (render + read-back) per built-in world."""

from __future__ import annotations

import math
import statistics
import time

from beesight.sitl.config import SimulationConfig
from beesight.sitl.render.renderer import Renderer
from beesight.sitl.world.files import builtin_world_names, load_world
from beesight.vision.frames import rotation_world_from_body


def _frame_s(renderer: Renderer, start, i: int, depth: bool) -> float:
    """Time one frame flying 1 m/s forward from ``start`` with a slight sway."""
    (n0, e0, d0), yaw = start
    t = i * 0.1
    pos = (n0 + t * math.cos(yaw), e0 + t * math.sin(yaw), d0)
    r = rotation_world_from_body(0.05 * math.sin(t), 0.03 * math.cos(t), yaw)
    t0 = time.perf_counter()
    renderer.render(pos, r, t, depth=depth)
    return time.perf_counter() - t0


def run(cfg: SimulationConfig, frames: int = 200) -> None:
    k = cfg.camera.intrinsics()
    print(
        f"beesight bench render: {k.width_px}x{k.height_px}, median of {frames} frames "
        f"flying 1 m/s forward from the start pose with a slight sway"
    )
    print(f"{'world':<24}{'triangles':>10}{'ms/frame':>10}{'+depth ms':>11}")
    for name in builtin_world_names():
        world = load_world(name)
        renderer = Renderer(
            world, k, cfg.sitl.camera.near_m, cfg.sitl.camera.far_m, cfg.sitl.camera.anisotropy
        )
        start = (world.start.position_ned_m, math.radians(world.start.yaw_deg))
        _frame_s(renderer, start, 0, True)
        plain = statistics.median(_frame_s(renderer, start, i, False) for i in range(frames))
        with_depth = statistics.median(
            _frame_s(renderer, start, i, True) for i in range(max(1, frames // 2))
        )
        print(
            f"{name:<24}{renderer.triangle_count:>10}{1e3 * plain:>10.2f}{1e3 * with_depth:>11.2f}"
        )
        renderer.release()
