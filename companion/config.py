"""The application's configuration: ``config/default.toml`` overlaid by an optional user file.

Every section is a validated dataclass (see :mod:`vision.schema`); a user file may set any
subset of keys. Errors name the file, the dotted key and what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from control.config import ControlConfig
from vision.config import CameraConfig, VisionConfig
from vision.schema import CONFIG_DIR, Section, from_table, read_toml, setting

DEFAULT_CONFIG_PATH = CONFIG_DIR / "default.toml"


@dataclass(frozen=True)
class BeesightConfig(Section):
    camera: CameraConfig = setting(CameraConfig())
    vision: VisionConfig = setting(VisionConfig())
    control: ControlConfig = setting(ControlConfig())


def load_config(path: str | Path | None = None) -> BeesightConfig:
    """Defaults from ``config/default.toml``, then the keys of ``path`` (if given) over them."""
    defaults = from_table(
        BeesightConfig, read_toml(DEFAULT_CONFIG_PATH), source=str(DEFAULT_CONFIG_PATH)
    )
    if path is None:
        return defaults
    path = Path(path)
    return from_table(BeesightConfig, read_toml(path), source=str(path), base=defaults)
