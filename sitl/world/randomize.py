"""Flight conditions drawn from the run's seed (``[sitl.randomize]``), so that a benchmark over
seeds is a sample of conditions and its rates are statistics, not one flight repeated.

Each seed draws, from its own stream (``np.random.default_rng([seed, 7])``), within the
configured bounds: the start position (north, east) and heading, the camera's sensor noise and
exposure, the gusts, every material's texture seed, and when each moving obstacle starts. Off
(``enabled = false``, ``beesight sim --nominal``), the world and config are flown as written.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from beesight.sitl.config import SimulationConfig
from beesight.sitl.world.model import World


@dataclasses.dataclass(frozen=True)
class Conditions:
    """What a seed drew (for the run's record)."""

    start_offset_ne_m: tuple[float, float] = (0.0, 0.0)
    start_yaw_offset_deg: float = 0.0
    noise_std_grey: float = 0.0
    exposure_gain: float = 1.0
    gust_std_m_s: float = 0.0
    texture_seed_offset: int = 0
    motion_delays_s: tuple[float, ...] = ()

    def as_dict(self) -> dict:
        return {
            k: list(v) if isinstance(v, tuple) else (round(v, 4) if isinstance(v, float) else v)
            for k, v in dataclasses.asdict(self).items()
        }


def draw(cfg: SimulationConfig, world: World) -> Conditions:
    r = cfg.sitl.randomize
    if not r.enabled:
        return Conditions()
    rng = np.random.default_rng([cfg.sitl.seed, 7])
    u = rng.uniform
    n = len(world.moving)
    return Conditions(
        start_offset_ne_m=(
            float(u(-r.start_position_m, r.start_position_m)),
            float(u(-r.start_position_m, r.start_position_m)),
        ),
        start_yaw_offset_deg=float(u(-r.start_yaw_deg, r.start_yaw_deg)),
        noise_std_grey=float(u(r.noise_std_grey[0], r.noise_std_grey[1])),
        exposure_gain=float(u(r.exposure_gain[0], r.exposure_gain[1])),
        gust_std_m_s=float(u(r.gust_std_m_s[0], r.gust_std_m_s[1])),
        texture_seed_offset=int(rng.integers(1, 1_000_000)) if r.texture_seeds else 0,
        motion_delays_s=tuple(float(d) for d in u(0.0, r.motion_delay_s, n)) if n else (),
    )


def apply(cfg: SimulationConfig, world: World, c: Conditions) -> tuple[SimulationConfig, World]:
    """``cfg`` and ``world`` under conditions ``c`` (added to what they configure)."""
    if c == Conditions():
        return cfg, world
    s = cfg.sitl
    camera = dataclasses.replace(
        s.camera,
        noise_std_grey=math.hypot(s.camera.noise_std_grey, c.noise_std_grey),
        exposure_gain=min(10.0, s.camera.exposure_gain * c.exposure_gain),
    )
    wind = dataclasses.replace(s.wind, gust_std_m_s=math.hypot(s.wind.gust_std_m_s, c.gust_std_m_s))
    cfg = dataclasses.replace(cfg, sitl=dataclasses.replace(s, camera=camera, wind=wind))
    n, e, d = world.start.position_ned_m
    start = dataclasses.replace(
        world.start,
        position_ned_m=(n + c.start_offset_ne_m[0], e + c.start_offset_ne_m[1], d),
        yaw_deg=world.start.yaw_deg + c.start_yaw_offset_deg,
    )
    materials = {
        k: dataclasses.replace(m, seed=m.seed + c.texture_seed_offset)
        for k, m in world.materials.items()
    }
    delays = iter(c.motion_delays_s)

    def delayed(o):
        if o.motion is None:
            return o
        motion = dataclasses.replace(o.motion, start_delay_s=o.motion.start_delay_s + next(delays))
        return dataclasses.replace(o, motion=motion)

    world = dataclasses.replace(
        world,
        start=start,
        materials=materials,
        boxes=tuple(delayed(b) for b in world.boxes),
        cylinders=tuple(delayed(cy) for cy in world.cylinders),
    )
    return cfg, world


def randomized(cfg: SimulationConfig, world: World) -> tuple[SimulationConfig, World, Conditions]:
    c = draw(cfg, world)
    cfg, world = apply(cfg, world, c)
    return cfg, world, c
