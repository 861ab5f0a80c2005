"""Configuration of the control stage (``[control]`` in config/default.toml)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from beesight.config.errors import ConfigError
from beesight.config.schema import Section, setting


@dataclass(frozen=True)
class SetpointConfig(Section):
    """De-normalisation (the paper's weight factors) and shaping of the velocity command."""

    lateral_weight_m_s: float = setting(
        1.5, gt=0.0, le=20.0, help="angle (-1..1) times this = right velocity"
    )
    forward_weight_m_s: float = setting(
        1.5, gt=0.0, le=20.0, help="speed (0..1) times this = forward velocity"
    )
    max_forward_m_s: float = setting(1.5, ge=0.0, le=20.0)
    max_lateral_m_s: float = setting(1.0, ge=0.0, le=20.0)
    max_forward_accel_m_s2: float = setting(1.5, gt=0.0, le=50.0, help="slew limit")
    max_lateral_accel_m_s2: float = setting(3.0, gt=0.0, le=50.0, help="slew limit")
    lowpass_time_constant_s: float = setting(0.0, ge=0.0, le=10.0, help="0 = off")


@dataclass(frozen=True)
class AltitudeConfig(Section):
    """Hold a height above ground with the down velocity (when the height is known)."""

    enabled: bool = setting(True)
    target_height_m: float = setting(1.5, gt=0.0, le=100.0)
    gain_per_s: float = setting(1.0, gt=0.0, le=20.0, help="down m/s per metre of error")
    max_vertical_m_s: float = setting(0.5, gt=0.0, le=5.0)


@dataclass(frozen=True)
class NearnessConfig(Section):
    """The ``near_left`` / ``near_middle`` / ``near_right`` model inputs.

    Optical flow is speed times nearness, so a slowed vehicle reads a close wall as far. The
    near_* inputs are the region flows scaled to what ``reference_forward_m_s`` would give:
    flow x reference / max(forward speed, ``min_forward_m_s``), saturated to 0-10. At the
    reference speed they equal left / middle / right; slowed down (in a bend, in a crawl) a
    close wall still reads high. Without the vehicle's velocity (LOCAL_POSITION_NED) they pass
    the flows unscaled.
    """

    reference_forward_m_s: float = setting(0.9, gt=0.0, le=10.0)
    min_forward_m_s: float = setting(0.3, gt=0.0, le=10.0)


@dataclass(frozen=True)
class FrontalConfig(Section):
    """The frontal stage (:mod:`control.frontal`), beesight's addition to the paper: brake
    short of, sidestep around and re-measure what is ahead, from the surface points the vision
    stage measures. ``enabled = false`` flies the paper's models alone (to reproduce the
    paper's results)."""

    enabled: bool = setting(True)
    stop_distance_m: float = setting(1.0, gt=0.0, le=20.0, help="held this far short")
    braking_m_s2: float = setting(1.0, gt=0.0, le=10.0)
    reaction_time_s: float = setting(0.5, ge=0.0, le=5.0, help="a frame, the autopilot's lag")
    path_half_width_m: float = setting(
        0.45, gt=0.0, le=5.0, help="the band the vehicle sweeps, each side (radius + margin)"
    )
    evade_distance_m: float = setting(3.0, gt=0.0, le=30.0, help="nearer in the path: sidestep")
    lookahead_m: float = setting(6.0, gt=0.0, le=50.0, help="points farther are not kept")
    evade_speed_m_s: float = setting(0.7, gt=0.0, le=5.0)
    max_shift_m: float = setting(2.5, gt=0.0, le=20.0, help="farthest gap looked for")
    memory_m: float = setting(
        1.5, gt=0.0, le=20.0, help="points remembered over this much flight, moved along"
    )
    band_above_m: float = setting(1.0, gt=0.0, le=20.0, help="surfaces higher above are ignored")
    band_below_m: float = setting(1.0, gt=0.0, le=20.0, help="and lower below the camera")
    ground_margin_m: float = setting(0.35, ge=0.0, le=5.0, help="the ground is never ahead")
    remeasure_speed_m_s: float = setting(0.25, gt=0.0, le=2.0, help="held: parallax sidestep")
    remeasure_max_m: float = setting(10.0, gt=0.0, le=20.0, help="each side, then blocked")
    return_speed_m_s: float = setting(
        0.3, ge=0.0, le=2.0, help="the way clear: back toward the track it stepped off; 0 = stay"
    )
    looming_evade_s: float = setting(
        3.0, ge=0.0, le=10.0, help="something this close to contact in the centre: sidestep"
    )
    retreat_speed_m_s: float = setting(
        0.5, ge=0.0, le=2.0, help="something coming and no side free: back away this fast"
    )
    retreat_max_m: float = setting(
        2.0, ge=0.0, le=10.0, help="at most this far back along the way it came; 0 = never"
    )

    map_enabled: bool = setting(
        True, help="every move consults the local obstacle map (control/obstacle_map.py)"
    )
    unseen_allowance_m: float = setting(
        0.2, ge=0.0, le=10.0, help="a move may go this far into space never seen (0: none)"
    )
    unseen_speed_m_s: float = setting(
        0.7,
        ge=0.0,
        le=2.0,
        help="beyond the allowance, into space never seen at most this fast; 0: not at all",
    )
    lane_keep_s: float = setting(
        2.0, ge=0.0, le=120.0, help="where something crossed stays closed ahead this long"
    )
    inward_lanes: bool = setting(
        True, help="something beside walking toward the path closes the path at its depth"
    )

    def validate(self) -> None:
        if self.evade_distance_m <= self.stop_distance_m:
            raise ConfigError(
                f"must exceed stop_distance_m ({self.stop_distance_m}); got "
                f"{self.evade_distance_m}",
                key="evade_distance_m",
            )


@dataclass(frozen=True)
class LowConfidenceConfig(Section):
    """What to do when vision cannot see (no texture, dark): never read it as "far away".

    One side blind: crawl forward, never sidestep towards it and ease away from it at least
    at the crawl speed. The middle blind: crawl.
    Both sides blind: ``both_sides_action``. The whole frame blind: hold.
    """

    threshold: float = setting(0.3, ge=0.0, le=1.0, help="region confidence below = blind")
    crawl_m_s: float = setting(0.2, ge=0.0, le=2.0)
    both_sides_action: Literal["hold", "crawl"] = setting("hold")


@dataclass(frozen=True)
class ControlConfig(Section):
    model: str = setting(
        "center_flying_speed", help="config/models/NAME.toml, or a path to a model file"
    )
    evaluation: Literal["compiled", "exact"] = setting("compiled")
    compile_max_nodes: int = setting(50_000, ge=100, le=2_000_000)
    compile_cache: bool = setting(
        True, help="keep compiled surfaces on disk (~/.cache/beesight/surfaces)"
    )
    cruise_speed: float = setting(
        0.6,
        ge=0.0,
        le=1.0,
        help="normalised speed where a model has no speed output, "
        "or no speed rule fires and the model sets no default",
    )
    setpoint: SetpointConfig = setting(SetpointConfig())
    altitude: AltitudeConfig = setting(AltitudeConfig())
    low_confidence: LowConfidenceConfig = setting(LowConfidenceConfig())
    nearness: NearnessConfig = setting(NearnessConfig())
    frontal: FrontalConfig = setting(FrontalConfig())

    def validate(self) -> None:
        if not self.model.strip():
            raise ConfigError("must name a model", key="model")
