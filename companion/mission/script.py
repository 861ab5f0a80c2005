"""Mission scripts: a Python file with ``run(m)`` (and optionally ``WORLD``, the built-in
world it is written for), which flies the same on a board and in the SITL.

    # corner_turn.py (built in: config/missions/corner_turn.py)
    WORLD = "corner"

    def run(m):
        m.fly_to((15.5, 0.0))
        m.turn_to(90)
        return m.fly_to((15.5, 13.0))

On a board, ``python3 corner_turn.py --connect ... --camera ...`` (its ``__main__``
calls :func:`fly_script`): connect, wait for a position estimate, GUIDED (ArduPilot) or
OFFBOARD (PX4), arm, take off, ``run(m)``, land. ``beesight sim --mission FILE`` (or a
built-in's name, ``--mission corner_turn``) runs the same ``run(m)`` in the lockstep SITL after
the same preamble.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from beesight.config.errors import ConfigError
from beesight.config.schema import CONFIG_DIR


@dataclass(frozen=True)
class MissionScript:
    path: Path
    run: Callable
    world: str | None
    takeoff_m: float | None


def load_script(path: str | Path) -> MissionScript:
    """The script at ``path`` (or the built-in mission of that name); a ConfigError naming it
    when it cannot be loaded or has no ``run(m)``."""
    p = Path(path)
    if not p.is_file() and (MISSIONS_DIR / f"{path}.py").is_file():
        p = MISSIONS_DIR / f"{path}.py"
    if not p.is_file():
        names = ", ".join(m.stem for m in example_missions())
        raise ConfigError(f"no such mission script (built in: {names})", source=str(p))
    spec = importlib.util.spec_from_file_location(f"beesight_mission_{p.stem}", p)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # a script's own error, shown with its file
        raise ConfigError(f"cannot load: {type(exc).__name__}: {exc}", source=str(p)) from exc
    run = getattr(module, "run", None)
    if not callable(run):
        raise ConfigError("defines no run(m) function", source=str(p), key="run")
    return MissionScript(p, run, getattr(module, "WORLD", None), getattr(module, "TAKEOFF_M", None))


MISSIONS_DIR = CONFIG_DIR / "missions"
"""The built-in mission scripts (package data of ``beesight.config``)."""


def example_missions() -> list[Path]:
    """The built-in example mission scripts (``config/missions/*.py`` that name a ``WORLD``)."""
    return sorted(p for p in MISSIONS_DIR.glob("*.py") if "\nWORLD = " in p.read_text())


class _End:
    why = "close"


@contextlib.contextmanager
def flight(m, say: Callable[[str], None]):
    """A flight on the mission ``m`` (``beesight fly``, a script's ``__main__``): however it
    ends, ``m.close(why)`` runs the stop path. A stop request (a signal) or the pilot's
    takeover ends it cleanly, said through ``say``; any other exception goes on, its name in
    the stop path's reason. The ``with`` block sets ``why`` of the yielded object."""
    from beesight.companion.loop.guard import PilotTookOver, StopRequested

    end = _End()
    try:
        yield end
    except (StopRequested, PilotTookOver) as exc:
        end.why = str(exc)
        say(f"ended: {exc}")
    except BaseException as exc:
        end.why = f"{type(exc).__name__}: {exc}"
        raise
    finally:
        m.close(end.why)


def fly_script(run: Callable, description: str = "") -> int:
    """A script's ``__main__`` on a board: the preamble, ``run(m)``, land."""
    from beesight.companion.mission.api import Mission

    p = argparse.ArgumentParser(description=description)
    p.add_argument("--connect", default="udpout:127.0.0.1:14550")
    p.add_argument("--camera", default="http://127.0.0.1:8080/stream.mjpg")
    p.add_argument("--height", type=float, default=1.5, help="take-off height, m")
    p.add_argument("--config", help="TOML overriding the defaults")
    p.add_argument("--log-dir")
    p.add_argument("--strict", action="store_true", help="refuse unsafe autopilot failsafes")
    args = p.parse_args()
    m = Mission(
        args.connect,
        camera=args.camera,
        config=args.config,
        log_dir=Path(args.log_dir) if args.log_dir else None,
        on_event=lambda ev: print(f"{ev.time_s:10.2f} {ev.kind.value} {ev.detail}", flush=True),
    )
    m.guard.on_phase = lambda phase: print(f"mission: phase {phase.value}", flush=True)
    m.guard.on_phase(m.guard.phase)
    with flight(m, lambda text: print(f"mission: {text}", flush=True)) as end:
        m.preflight(strict=args.strict)
        m.engage(args.height)
        result = run(m)
        print(f"mission: {result}", flush=True)
        if m.guard.ours() and m.guard.stop_reason is None:
            m.land()  # never after a takeover or a stop request
        end.why = "mission done"
    return 0
