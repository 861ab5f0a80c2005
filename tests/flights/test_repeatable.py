"""A seed flies the same flight whatever else the machine is doing: the conditions come from
the seed, the charged compute latency from the config (a fixed figure by default)."""

from __future__ import annotations

import dataclasses
import multiprocessing
import time

import pytest

from beesight.sitl.flights.flight import LockstepFlight
from beesight.sitl.flights.sim import configure
from beesight.sitl.world.files import load_world


def _burn(seconds: float) -> None:
    end = time.monotonic() + seconds
    x = 0
    while time.monotonic() < end:
        x += 1


def _fly(cfg, world: str):
    r = LockstepFlight(cfg, load_world(world), 5.0).run()
    frames = [(f.t_s, f.sent, f.reason, f.decision) for f in r.frames]
    return frames, [(s.t_s, s.pos, s.vel, s.yaw) for s in r.samples]


def _loaded(fn, *args):
    """``fn(*args)`` while two other processes keep every core of this machine busy."""
    ctx = multiprocessing.get_context("spawn")
    burners = [ctx.Process(target=_burn, args=(60.0,)) for _ in range(2)]
    for b in burners:
        b.start()
    try:
        return fn(*args)
    finally:
        for b in burners:
            b.kill()
            b.join()


@pytest.mark.parametrize("world", ["dynamic"])
def test_a_seed_repeats_exactly_on_a_loaded_machine(world):
    """Randomized conditions (seed 3), the default latency: a quiet flight and one flown
    while the machine is loaded write the same frames and the same trajectory."""
    cfg = configure(None, world, None, None, 3)
    assert cfg.sitl.compute_latency == "fixed"
    quiet = _fly(cfg, world)
    loaded = _loaded(_fly, cfg, world)
    assert len(quiet[0]) > 30
    assert quiet == loaded


def test_the_charged_latency_shapes_the_flight():
    """The latency is part of the experiment (a slower board flies differently), which is
    why it must come from the config, not from the machine's load."""
    cfg = configure(None, "dynamic", None, None, 3)
    fast = _fly(cfg, "dynamic")
    slow = dataclasses.replace(cfg, sitl=dataclasses.replace(cfg.sitl, compute_latency_ms=150.0))
    assert _fly(slow, "dynamic") != fast
