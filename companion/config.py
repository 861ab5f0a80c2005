"""The application's configuration: ``config/default.toml`` overlaid by an optional user file.

Every section is a validated dataclass (see :mod:`beesight.config.schema`); a user file may set any
subset of keys. Errors name the file, the dotted key and what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from beesight.companion.settings import CompanionConfig
from beesight.config.dump import dump_toml, merge_tables, section_table
from beesight.config.schema import CONFIG_DIR, Section, from_table, read_toml, setting
from beesight.control.config import ControlConfig
from beesight.vision.config import CameraConfig, VisionConfig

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


def effective_toml(path: str | Path | None = None) -> str:
    """The configuration a flight uses, as TOML: the defaults with ``path``'s keys over them,
    every section validated; the harness's tables (``[sitl]``, validated by the SITL when it
    runs) merged the same way."""
    cfg = load_config(path)
    table = section_table(cfg)
    harness = {k: v for k, v in read_toml(DEFAULT_CONFIG_PATH).items() if k in HARNESS_SECTIONS}
    if path is not None:
        user = read_toml(Path(path))
        harness = merge_tables(harness, {k: v for k, v in user.items() if k in HARNESS_SECTIONS})
    source = str(path) if path is not None else "(none)"
    head = f"# beesight effective configuration: {DEFAULT_CONFIG_PATH} overlaid by {source}\n\n"
    return head + dump_toml({**table, **harness})
