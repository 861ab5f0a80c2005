"""``beesight bench soak``: one long lockstep flight with memory and per-frame time sampled
each simulated minute; growth beyond noise would show a leak."""

from __future__ import annotations

import dataclasses
import statistics

from companion.flight_log import rss_mb
from sitl.flight import LockstepFlight
from sitl.sim import configure
from sitl.world_file import load_world


def run(world_name: str = "pillars", minutes: float = 30.0) -> list[dict]:
    cfg = configure(None, world_name, None, None, None)
    world = dataclasses.replace(load_world(world_name), goal=None)  # fly on, never "arrive"
    flight = LockstepFlight(cfg, world, duration_s=60.0 * minutes)
    flight.keep_frames = 100  # bounded records: growth would then be a leak
    samples: list[dict] = []
    state = {"next": 0.0}

    def sample(t_s: float) -> None:
        if t_s + 1e-9 < state["next"]:
            return
        state["next"] += 60.0
        window = flight.frame_ms[-600:]  # the last simulated minute
        samples.append(
            {
                "t_min": round(t_s / 60.0, 2),
                "rss_mb": round(rss_mb(), 1),
                "frame_ms_median": round(statistics.median(window), 3) if window else None,
            }
        )

    flight.on_frame = sample
    result = flight.run()
    print(
        f"beesight bench soak: {world_name} (no goal), {minutes:g} simulated minutes, "
        f"ended: {result.metrics.exit_reason} at {result.metrics.flight_time_s / 60:.1f} min"
    )
    print(f"{'t (min)':>8}{'RSS MB':>9}{'frame ms':>10}")
    for s in samples:
        print(f"{s['t_min']:>8}{s['rss_mb']:>9}{s['frame_ms_median'] or float('nan'):>10.3f}")
    if len(samples) > 2:
        growth = samples[-1]["rss_mb"] - samples[1]["rss_mb"]
        print(
            f"RSS growth after the first minute: {growth:+.1f} MB; real-time factor "
            f"{result.metrics.real_time_factor:.1f}x"
        )
    return samples
