"""Control stage: fuzzy controllers (paper, II.F-G) and velocity setpoints with sidestep."""

from control.compiled import CompiledModel
from control.config import ControlConfig
from control.controller import AvoidanceController, build_evaluator
from control.model import FuzzyModel, load_model, parse_model
from control.types import ControlDecision, FuzzyOutput, Guard, VelocitySetpoint

__all__ = [
    "AvoidanceController",
    "CompiledModel",
    "ControlConfig",
    "ControlDecision",
    "FuzzyModel",
    "FuzzyOutput",
    "Guard",
    "VelocitySetpoint",
    "build_evaluator",
    "load_model",
    "parse_model",
]
