"""Configuration of the SITL harness (``[sitl]`` in config/default.toml)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from companion.config import BeesightConfig, load_config
from vision.errors import ConfigError
from vision.schema import Section, setting


@dataclass(frozen=True)
class SimCameraConfig(Section):
    """The virtual camera beyond its intrinsics ([camera]): clipping and optional realism."""

    near_m: float = setting(0.05, gt=0.0, le=10.0)
    far_m: float = setting(300.0, gt=1.0, le=10_000.0)
    anisotropy: float = setting(1.0, ge=1.0, le=16.0, help="texture filtering; 1 = trilinear")
    exposure_gain: float = setting(1.0, gt=0.0, le=10.0, help="pixel values times this")
    noise_std_grey: float = setting(0.0, ge=0.0, le=100.0, help="seeded Gaussian sensor noise")

    def validate(self) -> None:
        if self.far_m <= self.near_m:
            raise ConfigError(f"must exceed near_m ({self.near_m}); got {self.far_m}", key="far_m")


@dataclass(frozen=True)
class SitlConfig(Section):
    world: str = setting("straight_corridor", help="config/worlds/NAME.toml or a path")
    seed: int = setting(0, ge=0, le=2**63 - 1)
    camera: SimCameraConfig = setting(SimCameraConfig())


@dataclass(frozen=True)
class SimulationConfig(BeesightConfig):
    """Everything a SITL run uses: the companion's configuration plus the harness's."""

    sitl: SitlConfig = setting(SitlConfig())


def load_sim_config(path: str | Path | None = None) -> SimulationConfig:
    return load_config(path, schema=SimulationConfig)
