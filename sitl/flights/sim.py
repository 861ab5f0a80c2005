"""``beesight sim``: one SITL flight on the built-in defaults or the options given, written
to a run folder with its report."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

from beesight.companion.mission.script import MissionScript
from beesight.companion.report import write_report
from beesight.sitl.config import SimulationConfig, load_sim_config
from beesight.sitl.flights.flight import LockstepFlight
from beesight.sitl.flights.records import write_run_folder
from beesight.sitl.flights.truth_log import write_sitl_json
from beesight.sitl.world.files import load_world


def configure(
    config_path: str | None,
    world: str | None,
    model: str | None,
    flow: str | None,
    seed: int | None,
    autopilot: str | None = None,
    nominal: bool = False,
) -> SimulationConfig:
    """The run's config; ``nominal`` flies the world as written (no conditions drawn from the
    seed, ``[sitl.randomize] enabled = false``)."""
    cfg = load_sim_config(config_path)
    if nominal:
        s = cfg.sitl
        cfg = dataclasses.replace(
            cfg,
            sitl=dataclasses.replace(s, randomize=dataclasses.replace(s.randomize, enabled=False)),
        )
    if autopilot:
        cfg = dataclasses.replace(cfg, sitl=dataclasses.replace(cfg.sitl, autopilot=autopilot))
    if world:
        cfg = dataclasses.replace(cfg, sitl=dataclasses.replace(cfg.sitl, world=world))
    if model:
        cfg = dataclasses.replace(cfg, control=dataclasses.replace(cfg.control, model=model))
    if flow:
        v = cfg.vision
        cfg = dataclasses.replace(
            cfg, vision=dataclasses.replace(v, flow=dataclasses.replace(v.flow, method=flow))
        )
    if seed is not None:
        cfg = dataclasses.replace(cfg, sitl=dataclasses.replace(cfg.sitl, seed=seed))
    return cfg


def config_text(cfg: SimulationConfig) -> str:
    """The configuration used, as TOML-like text (every key, for the record)."""

    def emit(prefix, obj, lines):
        scalars, tables = [], []
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            (tables if dataclasses.is_dataclass(v) else scalars).append((f.name, v))
        if scalars:
            lines.append(f"[{prefix}]")
            for k, v in scalars:
                lines.append(f"{k} = {json.dumps(list(v) if isinstance(v, tuple) else v)}")
            lines.append("")
        for k, v in tables:
            emit(f"{prefix}.{k}" if prefix else k, v, lines)

    lines: list[str] = []
    emit("", cfg, lines)
    return "\n".join(lines)


def run_sim(
    cfg: SimulationConfig,
    out: Path | None = None,
    duration_s: float = 40.0,
    video: bool = False,
    progress: bool = True,
    script: MissionScript | None = None,
) -> tuple[Path, dict]:
    """One lockstep flight written to ``out`` with its report; ``script``: a mission script
    flown instead of plain avoidance (its targets and legs drawn and tabled, mission.json)."""
    world = load_world(cfg.sitl.world)
    name = (
        f"sim-{world.name}-{cfg.sitl.autopilot}-{cfg.control.model}-{cfg.vision.flow.method}"
        f"-s{cfg.sitl.seed}-{time.strftime('%Y%m%d-%H%M%S')}"
    )
    out = out or Path("runs") / name
    out.mkdir(parents=True, exist_ok=True)
    flight = LockstepFlight(
        cfg,
        world,
        duration_s,
        out=out,
        video_path=(out / "camera.mp4") if video else None,
        progress=progress,
        script=script,
    )
    result = flight.run()
    write_flight_folder(out, cfg, flight, result)
    return out, result.metrics.as_dict()


def write_flight_folder(
    out: Path, cfg: SimulationConfig, flight: LockstepFlight, result, plotly_js: str | None = None
) -> Path:
    """A flown lockstep flight's files beside the companion's logs, and its report
    (``plotly_js``: see :func:`beesight.companion.report.write_report`)."""
    write_run_folder(out, config_text(cfg), result)
    write_sitl_json(out, flight.world, flight.t0_s, flight.home_ned_m[:2], "lockstep")
    return write_report(out, plotly_js)
