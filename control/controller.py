"""The avoidance controller: RegionFlow -> fuzzy model -> shaped VelocitySetpoint."""

from __future__ import annotations

import math
from typing import Protocol

from control.compiled import CompiledModel
from control.config import ControlConfig
from control.features import feature_vector
from control.model import FuzzyModel, load_model, model_path
from control.shaping import (
    FrontalBrake,
    altitude_down_m_s,
    apply_guard,
    clamp,
    denormalise,
    guard_for,
    lowpass,
    slew,
)
from control.types import ControlDecision, FuzzyOutput, Guard, VelocitySetpoint
from vision.types import RegionFlow


class FuzzyEvaluator(Protocol):
    model: FuzzyModel

    def evaluate(self, values: tuple[float, ...]) -> FuzzyOutput: ...


_COMPILED: dict[tuple, CompiledModel] = {}  # compiled surfaces are read-only once built


def build_evaluator(cfg: ControlConfig, model: FuzzyModel | None = None) -> FuzzyEvaluator:
    """The configured evaluator. A compiled model file is compiled once per process (keyed
    by its path, modification time and the compile settings): a second flight, a re-engaged
    loop or a SITL calibration pass then costs nothing (~1 s each otherwise)."""
    if model is None and cfg.evaluation == "compiled":
        path = model_path(cfg.model)
        try:
            key = (str(path.resolve()), path.stat().st_mtime_ns, cfg.cruise_speed)
        except OSError:
            key = None  # load_model below names the missing file
        if key is not None:
            key += (cfg.compile_max_nodes,)
            if key not in _COMPILED:
                _COMPILED[key] = CompiledModel(
                    load_model(cfg.model), cfg.cruise_speed, max_nodes=cfg.compile_max_nodes
                )
            return _COMPILED[key]
    model = model if model is not None else load_model(cfg.model)
    if cfg.evaluation == "exact":
        from control.exact import ExactModel  # scikit-fuzzy's control API: networkx, ~40 MB

        return ExactModel(model, cfg.cruise_speed)
    return CompiledModel(model, cfg.cruise_speed, max_nodes=cfg.compile_max_nodes)


class AvoidanceController:
    """Stateful (the previous command, for slew and low-pass), I/O-free.

    ``step`` is called once per vision result; the command it returns is bounded by the
    configured limits whatever the inputs.
    """

    def __init__(self, cfg: ControlConfig, evaluator: FuzzyEvaluator) -> None:
        self.cfg = cfg
        self.evaluator = evaluator
        self._features = feature_vector(evaluator.model.input_names, cfg.nearness)
        self._forward_m_s = 0.0
        self._right_m_s = 0.0
        self._last_t_s: float | None = None
        self.frontal = FrontalBrake(cfg.frontal)

    def reset(self) -> None:
        self._forward_m_s = self._right_m_s = 0.0
        self._last_t_s = None
        self.frontal.reset()

    def step(
        self, rf: RegionFlow | None, timestamp_s: float, height_m: float | None = None
    ) -> ControlDecision:
        cfg = self.cfg
        guard = guard_for(rf, cfg.low_confidence)
        fuzzy = None
        if rf is not None and guard is not Guard.BLIND_FRAME:
            fuzzy = self.evaluator.evaluate(self._features(rf))
            forward, right = denormalise(fuzzy.angle, fuzzy.speed, cfg.setpoint)
        else:
            forward = right = 0.0
        forward, right = apply_guard(forward, right, guard, cfg.low_confidence)

        dt_s = 0.0 if self._last_t_s is None else max(0.0, timestamp_s - self._last_t_s)
        if cfg.frontal.enabled:
            frontal = self.frontal
            if math.isfinite(dt_s):
                frontal.advance(self._forward_m_s, self._right_m_s, dt_s)
            frontal.update(rf, cfg.low_confidence.threshold)
            cap = frontal.cap_m_s()
            if forward > cap:
                forward = cap
                if guard is Guard.NORMAL:
                    guard = Guard.BLOCKED_AHEAD if frontal.blocked else Guard.BRAKING_AHEAD
        sp = cfg.setpoint
        if math.isfinite(dt_s) and dt_s > 0.0:
            forward = lowpass(self._forward_m_s, forward, sp.lowpass_time_constant_s, dt_s)
            right = lowpass(self._right_m_s, right, sp.lowpass_time_constant_s, dt_s)
            forward = slew(self._forward_m_s, forward, sp.max_forward_accel_m_s2, dt_s)
            right = slew(self._right_m_s, right, sp.max_lateral_accel_m_s2, dt_s)
        elif self._last_t_s is None:
            # first command: from rest, as far as one nominal 0.1 s step allows
            forward = slew(0.0, forward, sp.max_forward_accel_m_s2, 0.1)
            right = slew(0.0, right, sp.max_lateral_accel_m_s2, 0.1)
        else:
            forward, right = self._forward_m_s, self._right_m_s
        forward = min(sp.max_forward_m_s, max(0.0, forward))
        right = clamp(right, sp.max_lateral_m_s)
        self._forward_m_s, self._right_m_s, self._last_t_s = forward, right, timestamp_s
        down = altitude_down_m_s(height_m, cfg.altitude)
        setpoint = VelocitySetpoint(forward, right, down, 0.0, timestamp_s)
        return ControlDecision(setpoint, fuzzy, guard)
