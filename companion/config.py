"""The application's configuration: ``config/default.toml`` overlaid by an optional user file.

Every section is a validated dataclass (see :mod:`vision.schema`); a user file may set any
subset of keys. Errors name the file, the dotted key and what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from companion.settings import CompanionConfig
from control.config import ControlConfig
from vision.config import CameraConfig, VisionConfig
from vision.schema import CONFIG_DIR, Section, from_table, read_toml, setting

DEFAULT_CONFIG_PATH = CONFIG_DIR / "default.toml"
C = TypeVar("C", bound="BeesightConfig")


@dataclass(frozen=True)
class BeesightConfig(Section):
    camera: CameraConfig = setting(CameraConfig())
    vision: VisionConfig = setting(VisionConfig())
    control: ControlConfig = setting(ControlConfig())
    companion: CompanionConfig = setting(CompanionConfig())


HARNESS_SECTIONS = ("sitl",)
"""Top-level tables that belong to the SITL harness; it validates them (sitl.config)."""


def load_config(path: str | Path | None = None, schema: type[C] = BeesightConfig) -> C:
    """Defaults from ``config/default.toml``, then the keys of ``path`` (if given) over them.

    ``schema`` may be a subclass adding sections (the harness's); otherwise the harness's
    tables are left to it.
    """
    ignore = () if schema is not BeesightConfig else HARNESS_SECTIONS
    defaults = from_table(
        schema, read_toml(DEFAULT_CONFIG_PATH), source=str(DEFAULT_CONFIG_PATH), ignore=ignore
    )
    if path is None:
        return defaults
    path = Path(path)
    return from_table(schema, read_toml(path), source=str(path), base=defaults, ignore=ignore)
