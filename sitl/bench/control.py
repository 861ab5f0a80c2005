"""``beesight bench control``: exact (scikit-fuzzy) vs compiled fuzzy evaluation per model."""

from __future__ import annotations

import statistics
import time

import numpy as np

from beesight.control.compiled import CompiledModel
from beesight.control.config import ControlConfig
from beesight.control.controller import AvoidanceController
from beesight.control.exact import ExactModel
from beesight.control.model import load_model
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
