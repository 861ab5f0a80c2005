"""``beesight bench control``: exact (scikit-fuzzy) vs compiled fuzzy evaluation per model."""

from __future__ import annotations

import statistics
import time
from dataclasses import replace

import numpy as np

from beesight.control.compiled import CompiledModel
from beesight.control.config import ControlConfig
from beesight.control.controller import AvoidanceController
from beesight.control.exact import ExactModel
from beesight.control.frontal import FrontalStage
from beesight.control.map_check import MapCheck
from beesight.control.model import load_model
from beesight.control.types import Guard, Pose
from beesight.vision.ahead import AheadPoints
from beesight.vision.translation import CameraVelocity
from beesight.vision.types import RegionFlow, RegionStats

MODELS = ("center_flying", "center_flying_speed", "turn_at_threshold")


def _median_us(fn, inputs) -> float:
    times = []
    for x in inputs:
        t0 = time.perf_counter()
        fn(x)
        times.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(times)


def _region_flows(rng: np.random.Generator, n: int) -> list[RegionFlow]:
    def stats(v):
        return RegionStats(v * 20, v, 0.0, 1.0, 10.0, 1.0, 40)

    vals = rng.random((n, 3)) * 10
    return [
        RegionFlow(stats(a), stats(b), stats(c), 0.1 * i, 0.1, True)
        for i, (a, b, c) in enumerate(vals)
    ]


def run(cfg: ControlConfig, samples: int = 1000, seed: int = 7) -> None:
    print(
        f"beesight bench control: {samples} random inputs per model (seed {seed}); "
        f"error = max |compiled - exact| over the sample, % of the output's range"
    )
    print(
        f"{'model':<22}{'compile s':>10}{'nodes':>8}{'exact us':>10}{'compiled us':>13}"
        f"{'speedup':>9}{'step us':>9}{'max err %':>11}"
    )
    for name in MODELS:
        model = load_model(name)
        exact = ExactModel(model, cfg.cruise_speed)
        compiled = CompiledModel(model, cfg.cruise_speed, max_nodes=cfg.compile_max_nodes)
        rng = np.random.default_rng(seed)
        lo = np.array([v.universe[0] for v in model.inputs])
        hi = np.array([v.universe[1] for v in model.inputs])
        x = lo + rng.random((samples, len(lo))) * (hi - lo)
        rows = [tuple(r) for r in x]
        exact_us = _median_us(exact.evaluate, rows[: min(samples, 300)])
        compiled_us = _median_us(compiled.evaluate, rows * 5)
        e, c = exact.evaluate_many(x), compiled.evaluate_many(x)
        err = 0.0
        for out in model.outputs:
            ok = ~np.isnan(e[out.name]) & ~np.isnan(c[out.name])
            mismatch = int((np.isnan(e[out.name]) != np.isnan(c[out.name])).sum())
            if mismatch:
                print(f"  {name}.{out.name}: firing differs at {mismatch} inputs")
            span = out.universe[1] - out.universe[0]
            err = max(err, 100 * float(np.abs(e[out.name][ok] - c[out.name][ok]).max()) / span)
        ctrl = AvoidanceController(ControlConfig(model=name), compiled)
        flows = _region_flows(rng, 2000)
        step_us = _median_us(lambda rf, c=ctrl: c.step(rf, rf.timestamp_s, 1.5), flows)
        print(
            f"{name:<22}{compiled.compile_time_s:>10.2f}{compiled.node_count:>8}"
            f"{exact_us:>10.0f}{compiled_us:>13.2f}{exact_us / compiled_us:>8.0f}x"
            f"{step_us:>9.2f}{err:>11.3f}"
        )


def _corridor_frames(rng: np.random.Generator, n: int, speed_m_s: float = 1.0):
    """Frames flown at ``speed_m_s`` down a 3 m corridor, ~110 samples each (what the
    pipeline measures at 320x200), their depths known to 5-30 %, as the frontal stage gets
    them."""
    frames = []
    for i in range(n):
        x = rng.uniform(-0.9, 0.9, 110).astype(np.float32)
        y = rng.uniform(-0.5, 0.5, 110).astype(np.float32)
        z = np.minimum(1.5 / np.maximum(np.abs(x), 1e-3), 6.0).astype(np.float32)
        rel = rng.uniform(0.05, 0.3, 110).astype(np.float32)
        rho = (1.0 / z) * (1.0 + rel * rng.standard_normal(110).astype(np.float32))
        ahead = AheadPoints(
            x=x,
            y=y,
            rho_per_m=np.maximum(rho, 1e-3),
            sigma_per_m=rel / z,
            velocity=CameraVelocity(speed_m_s, 0.0, 0.0),
            timestamp_s=0.1 * i,
        )
        frames.append(replace(_region_flows(rng, 1)[0], timestamp_s=0.1 * i, ahead=ahead))
    return frames


def run_frontal(cfg: ControlConfig, frames: int = 600, seed: int = 7) -> None:
    """The frontal stage's per-frame cost (observe + shape), beside the fuzzy step: with its
    obstacle map and without, fed the same frames in turn (side by side, so a busy machine
    slows both alike), and the map's own share (update and the checks of every move)."""
    on = FrontalStage(replace(cfg.frontal, map_enabled=True))
    off = FrontalStage(replace(cfg.frontal, map_enabled=False))
    times: dict[str, list[float]] = {"on": [], "off": [], "map": [], "mover": []}
    mover = MapCheck(replace(cfg.frontal, map_enabled=True))  # the same frames, a door in them
    points = []
    for k, rf in enumerate(_corridor_frames(np.random.default_rng(seed), frames)):
        pose = Pose(0.1 * k, 0.0, 0.0)
        for name, stage in (("on", on), ("off", off)) if k % 2 else (("off", off), ("on", on)):
            t0 = time.perf_counter()
            stage.observe(rf, rf.timestamp_s, 1.5, (1.0, 0.0), pose)
            stage.shape(1.0, 0.0, Guard.NORMAL, rf, 0.1)
            times[name].append(time.perf_counter() - t0)
        points.append(on.point_count)
        t0 = time.perf_counter()  # the map alone, as the stage runs it
        on.check.observe(pose, (0.1, 0.0), rf.timestamp_s, rf.ahead, None, 1.5, False)
        on.check.bound(1.0, 0.3, Guard.NORMAL)
        times["map"].append(time.perf_counter() - t0)
        door = _with_a_mover(rf.ahead, k)
        t0 = time.perf_counter()
        mover.observe(pose, (0.1, 0.0), rf.timestamp_s, door, None, 1.5, True)
        mover.bound(1.0, 0.3, Guard.NORMAL)
        times["mover"].append(time.perf_counter() - t0)
    w = frames // 4  # once the memory has filled

    def ms(name: str, q: float = 50) -> float:
        return 1e3 * float(np.percentile(times[name][w:], q))

    print(
        f"frontal stage: {ms('on'):.3f} ms a frame median with its map, p99 {ms('on', 99):.3f}"
        f" ms; {ms('off'):.3f} ms without (p99 {ms('off', 99):.3f} ms); "
        f"{statistics.mean(points[w:]):.0f} points remembered "
        f"({frames} corridor frames at 1 m/s, 110 samples each)"
    )
    print(
        f"obstacle map: update and checks {ms('map'):.3f} ms a frame median, "
        f"p99 {ms('map', 99):.3f} ms ({on.check.map.occupied_count()} cells occupied); "
        f"with a mover in every frame (48 samples, its lane and where it was seen) "
        f"{ms('mover'):.3f} ms median, p99 {ms('mover', 99):.3f} ms"
    )


def _with_a_mover(ahead: AheadPoints, k: int) -> AheadPoints:
    """``ahead`` with a door sliding back and forth 3 m ahead on the left (48 samples, its
    lowest part 0.5 below the horizon), as ``vision.ahead`` reports what moves."""
    edge = -0.3 - 0.3 * abs((k % 20) - 10) / 10.0
    tan = (edge - np.linspace(0.0, 0.5, 48)).astype(np.float32)
    rate = np.full(48, 0.25 if (k % 20) < 10 else -0.25, np.float32)
    return replace(
        ahead, moving_tan=tan, moving_low_y=np.full(48, 0.5, np.float32), moving_tan_rate_s=rate
    )
