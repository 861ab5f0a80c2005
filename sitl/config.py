"""Configuration of the SITL harness (``[sitl]`` in config/default.toml)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from beesight.companion.config import BeesightConfig, load_config
from beesight.config.errors import ConfigError
from beesight.config.schema import Section, setting


@dataclass(frozen=True)
class SimCameraConfig(Section):
    """The virtual camera beyond its intrinsics ([camera]): clipping and optional realism."""

    near_m: float = setting(0.05, gt=0.0, le=10.0)
    far_m: float = setting(300.0, gt=1.0, le=10_000.0)
    anisotropy: float = setting(1.0, ge=1.0, le=16.0, help="texture filtering; 1 = trilinear")
    llvmpipe_threads: int = setting(
        0, ge=0, le=64, help="Mesa llvmpipe threads; 0 = on the calling thread"
    )
    exposure_gain: float = setting(1.0, gt=0.0, le=10.0, help="pixel values times this")
    noise_std_grey: float = setting(0.0, ge=0.0, le=100.0, help="seeded Gaussian sensor noise")

    def validate(self) -> None:
        if self.far_m <= self.near_m:
            raise ConfigError(f"must exceed near_m ({self.near_m}); got {self.far_m}", key="far_m")


@dataclass(frozen=True)
class WindConfig(Section):
    mean_ned_m_s: tuple[float, ...] = setting((0.0, 0.0, 0.0), ge=-30.0, le=30.0, length=3)
    gust_std_m_s: float = setting(0.0, ge=0.0, le=15.0, help="seeded gusts, per axis")
    gust_time_constant_s: float = setting(2.0, gt=0.0, le=60.0)


@dataclass(frozen=True)
class RandomizeConfig(Section):
    """Conditions each seed draws (uniformly, within these bounds) on top of the world and
    config as written (:mod:`sitl.world.randomize`); ``enabled = false`` (``--nominal``) flies them
    as written."""

    enabled: bool = setting(True)
    start_position_m: float = setting(0.2, ge=0.0, le=5.0, help="± north and east")
    start_yaw_deg: float = setting(2.0, ge=0.0, le=45.0, help="± heading")
    noise_std_grey: tuple[float, ...] = setting((0.0, 3.0), ge=0.0, le=50.0, length=2)
    exposure_gain: tuple[float, ...] = setting((0.85, 1.15), gt=0.0, le=5.0, length=2)
    gust_std_m_s: tuple[float, ...] = setting((0.0, 0.3), ge=0.0, le=10.0, length=2)
    texture_seeds: bool = setting(True, help="every material's texture seed drawn anew")
    motion_delay_s: float = setting(
        2.0, ge=0.0, le=60.0, help="moving obstacles start up to this late"
    )

    def validate(self) -> None:
        for key in ("noise_std_grey", "exposure_gain", "gust_std_m_s"):
            lo, hi = getattr(self, key)
            if lo > hi:
                raise ConfigError(f"must be [low, high] with low <= high; got {[lo, hi]}", key=key)


BOARD_LATENCY_MS = 30.0
"""The default charged frame-to-setpoint latency: a Raspberry Pi 4's p99. Measured here
(``beesight bench companion``, 2-core x86) the p99 is 7.6 ms; a Pi 4 core is commonly 3-4x
slower than this one, and 4 x 7.6 ms rounds to 30 ms (12 physics steps at 400 Hz). Fixed, so a
seed flies the same flight on any machine under any load."""


@dataclass(frozen=True)
class SitlConfig(Section):
    world: str = setting("straight_corridor", help="config/worlds/NAME.toml or a path")
    autopilot: Literal["ardupilot", "px4"] = setting(
        "ardupilot", help="the simulated autopilot's personality: ArduCopter or PX4"
    )
    px4_offboard_loss_action: Literal["POSCTL", "LOITER"] = setting(
        "POSCTL",
        help="PX4's COM_OBL_RC_ACT on offboard loss: POSCTL (its default; no sticks: it"
        " descends and lands) or LOITER (5, Hold)",
    )
    seed: int = setting(0, ge=0, le=2**63 - 1)
    physics_hz: float = setting(400.0, ge=400.0, le=4000.0)
    control_hz: float = setting(200.0, ge=50.0, le=4000.0, help="flight controller rate")
    autopilot_hz: float = setting(100.0, ge=10.0, le=1000.0, help="mode logic, telemetry")
    ready_after_s: float = setting(
        2.0, ge=0.0, le=120.0, help="time to a position estimate (arming allowed)"
    )
    mavlink_udp: str = setting("udpin:127.0.0.1:14550", help="'' to disable")
    mavlink_tcp: str = setting("tcpin:127.0.0.1:5760", help="'' to disable")
    signing_key_file: str = setting("", help="MAVLink 2 signing key file; '' = none")
    require_signing: bool = setting(False, help="reject unsigned and wrong-key messages")
    compute_latency: Literal["fixed", "measured", "off"] = setting(
        "fixed",
        help="lockstep: charge a fixed frame-to-setpoint latency (the target board's) to"
        " simulated time, the per-frame compute measured on this machine (once per flight"
        " or sweep), or nothing",
    )
    compute_latency_ms: float = setting(
        BOARD_LATENCY_MS,
        ge=0.0,
        le=2000.0,
        help="frame-to-setpoint latency for compute_latency = fixed",
    )
    camera: SimCameraConfig = setting(SimCameraConfig())
    wind: WindConfig = setting(WindConfig())
    randomize: RandomizeConfig = setting(RandomizeConfig())

    def validate(self) -> None:
        ratio = self.physics_hz / self.control_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(
                f"physics_hz ({self.physics_hz}) must be a multiple of it", key="control_hz"
            )


@dataclass(frozen=True)
class SimulationConfig(BeesightConfig):
    """Everything a SITL run uses: the companion's configuration plus the harness's."""

    sitl: SitlConfig = setting(SitlConfig())


def load_sim_config(path: str | Path | None = None) -> SimulationConfig:
    return load_config(path, schema=SimulationConfig)
