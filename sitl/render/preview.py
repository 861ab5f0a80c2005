"""``beesight world preview NAME``: the start view and a top-down map, as PNG files."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from beesight.sitl.config import SimulationConfig
from beesight.sitl.render.camera import VirtualCamera
from beesight.sitl.world.files import load_world
from beesight.sitl.world.map import save_world_map


def preview(
    name_or_path: str, cfg: SimulationConfig, out_dir: Path, t_s: float = 0.0
) -> tuple[Path, Path]:
    world = load_world(name_or_path)
    out_dir.mkdir(parents=True, exist_ok=True)
    camera = VirtualCamera(world, cfg.camera, cfg.sitl.camera, np.random.default_rng(cfg.sitl.seed))
    view = camera.render(
        world.start.position_ned_m, 0.0, 0.0, math.radians(world.start.yaw_deg), t_s
    ).bgr
    camera.release()
    view_path = out_dir / f"{world.name}_view.png"
    map_path = out_dir / f"{world.name}_map.png"
    big = cv2.resize(view, (view.shape[1] * 2, view.shape[0] * 2), interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(view_path), big)
    save_world_map(world, str(map_path), t_s=t_s)
    return view_path, map_path
