"""A run folder read back: the companion's own logs (every run, a board's too) and, from a
SITL run, the truth beside them. Nothing here needs the SITL installed.

Layouts: a lockstep ``sim`` writes everything in one folder; ``sim --processes`` and
``sim --firmware`` put the companion's logs in ``fly/`` and the SITL's in ``sitl/``."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from beesight.config.errors import BeesightError

COMPANION_FILES = ("frames.csv", "summary.json")


class ReportError(BeesightError):
    """The folder is not a run folder (or its logs cannot be read)."""


def _json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except ValueError as exc:
        raise ReportError(f"{path}: not JSON ({exc})") from exc


def _columns(path: Path) -> dict[str, np.ndarray]:
    """A CSV's numeric columns as float arrays (empty cells NaN) and text columns as str."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return {}
    out: dict[str, np.ndarray] = {}
    for key in rows[0]:
        values = [r[key] for r in rows]
        try:
            out[key] = np.array([float(v) if v != "" else math.nan for v in values])
        except ValueError:
            out[key] = np.array(values, dtype=object)
    return out


def _find(run: Path, name: str, subs: tuple[str, ...]) -> Path | None:
    for sub in ("", *subs):
        p = run / sub / name if sub else run / name
        if p.exists():
            return p
    return None


@dataclass
class RunData:
    """What a report is made of. ``frames``: frames.csv by column (the loop's clock, s);
    ``truth``: trajectory.csv (the SITL's, None on a board) on the truth's clock, which is
    the companion's minus ``clock_offset_s`` when the two are tied (lockstep)."""

    path: Path
    companion_dir: Path
    frames: dict[str, np.ndarray]
    summary: dict
    run: dict | None = None
    log_lines: list[str] = field(default_factory=list)
    metrics: dict | None = None  # the SITL's verdict (collision, goal)
    sitl: dict | None = None  # sitl.json: world, clock offset, local origin, kind
    truth: dict[str, np.ndarray] | None = None
    mission: dict | None = None
    config_text: str = ""
    mcap: Path | None = None
    map_npz: Path | None = None
    video: Path | None = None

    @property
    def has_truth(self) -> bool:
        return self.metrics is not None

    @property
    def kind(self) -> str:
        """lockstep / processes / firmware (the SITL), or board."""
        if self.sitl is not None:
            return self.sitl.get("kind", "sitl")
        return "sitl" if self.has_truth else "board"

    @property
    def t_s(self) -> np.ndarray:
        return self.frames.get("time_s", np.zeros(0))

    @property
    def clock_offset_s(self) -> float | None:
        return None if self.sitl is None else self.sitl.get("clock_offset_s")

    @property
    def origin_ne_m(self) -> tuple[float, float] | None:
        """The autopilot's local origin in the world (a SITL run), else None."""
        o = None if self.sitl is None else self.sitl.get("origin_ne_m")
        return None if o is None else (float(o[0]), float(o[1]))

    def column(self, name: str) -> np.ndarray:
        return self.frames.get(name, np.full(len(self.t_s), math.nan))

    def body_velocity_m_s(self) -> tuple[np.ndarray, np.ndarray]:
        """The vehicle's (forward, right) velocity at each frame, from the autopilot's
        LOCAL_POSITION_NED and heading as the companion logged them."""
        vn, ve, yaw = self.column("vn_m_s"), self.column("ve_m_s"), self.column("yaw_rad")
        c, s = np.cos(yaw), np.sin(yaw)
        return vn * c + ve * s, -vn * s + ve * c


def load_run(path: Path) -> RunData:
    """Read the run folder ``path`` (a ``sim`` run, or a ``fly`` run on a board)."""
    path = Path(path)
    if not path.is_dir():
        raise ReportError(f"{path}: no such run folder")
    frames_csv = _find(path, "frames.csv", ("fly",))
    if frames_csv is None:
        raise ReportError(
            f"{path}: not a run folder (no frames.csv here or in fly/); a run folder is what"
            " beesight fly --log-dir or beesight sim --out wrote"
        )
    comp = frames_csv.parent
    try:
        frames = _columns(frames_csv)
    except (OSError, csv.Error) as exc:
        raise ReportError(f"{frames_csv}: {exc}") from exc
    log = comp / "companion.log"
    traj = _find(path, "trajectory.csv", ("sitl",))
    cfg = _find(path, "config.toml", ("fly",))
    mcap = comp / "flight.mcap"
    return RunData(
        path=path,
        companion_dir=comp,
        frames=frames,
        summary=_json(comp / "summary.json") or {},
        run=_json(comp / "run.json"),
        log_lines=log.read_text(errors="replace").splitlines() if log.exists() else [],
        metrics=_json(path / "metrics.json"),
        sitl=_json(path / "sitl.json"),
        truth=_columns(traj) if traj is not None else None,
        mission=_json(path / "mission.json"),
        config_text=cfg.read_text() if cfg is not None else "",
        mcap=mcap if mcap.exists() else None,
        map_npz=comp / "map.npz" if (comp / "map.npz").exists() else None,
        video=path / "camera.mp4" if (path / "camera.mp4").exists() else None,
    )
