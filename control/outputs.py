"""Crisp outputs with their documented defaults (shared by both evaluation paths)."""

from __future__ import annotations

from beesight.control.model import FuzzyModel
from beesight.control.types import FuzzyOutput


def resolve_outputs(
    model: FuzzyModel, raw: dict[str, float | None], cruise_speed: float
) -> FuzzyOutput:
    """Apply each output's default where no rule fired (``raw[name] is None``).

    ``angle`` defaults to the model's default (0 unless set); ``speed`` to the model's
    default, or ``cruise_speed`` when the model gives none or has no speed output at all.
    """
    angle = raw.get("angle")
    speed = raw.get("speed")
    angle_var = model.output("angle")
    speed_var = model.output("speed")
    angle_default = angle_var.default if angle_var and angle_var.default is not None else 0.0
    speed_default = (
        speed_var.default
        if speed_var is not None and speed_var.default is not None
        else cruise_speed
    )
    return FuzzyOutput(
        angle=angle if angle is not None else angle_default,
        speed=speed if speed is not None else speed_default,
        angle_fired=angle is not None,
        speed_fired=speed is not None,
    )
