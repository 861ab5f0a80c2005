"""The avoidance controller: RegionFlow -> fuzzy model -> shaped VelocitySetpoint."""

from __future__ import annotations

import hashlib
import logging
import math
import os
from pathlib import Path
from typing import Protocol

import numpy as np

from beesight.control.compiled import CompiledModel
from beesight.control.config import ControlConfig
from beesight.control.features import feature_vector
from beesight.control.frontal import FrontalStage
from beesight.control.held_search import KEEP_BACK_M_S
from beesight.control.model import FuzzyModel, load_model, model_path
from beesight.control.shaping import (
    altitude_down_m_s,
    apply_guard,
    clamp,
    denormalise,
    guard_for,
    lowpass,
    slew,
)
from beesight.control.types import (
    ControlDecision,
    Course,
    FuzzyOutput,
    Guard,
    Pose,
    VelocitySetpoint,
)
from beesight.vision.types import RegionFlow

log = logging.getLogger("beesight.control")


class FuzzyEvaluator(Protocol):
    model: FuzzyModel

    def evaluate(self, values: tuple[float, ...]) -> FuzzyOutput: ...


_COMPILED: dict[tuple, CompiledModel] = {}  # compiled surfaces are read-only once built
CACHE_FORMAT = 1  # bump when the compiled tables change meaning
ARRIVAL_BRAKING_M_S2 = 0.5  # a mission leg slows into its target at this deceleration


def surface_cache_dir() -> Path:
    """Where compiled control surfaces are kept: $XDG_CACHE_HOME/beesight/surfaces (read
    when asked for, not at import), else ~/.cache/beesight/surfaces."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "beesight" / "surfaces"


def _surface_key(cfg: ControlConfig, model_bytes: bytes) -> str:
    h = hashlib.sha256(model_bytes)
    h.update(f"|{cfg.cruise_speed!r}|{cfg.compile_max_nodes}|v{CACHE_FORMAT}".encode())
    return h.hexdigest()[:32]


def _compiled(cfg: ControlConfig, cache_dir: Path | None) -> CompiledModel:
    """The compiled surface of the configured model file: from this process's memory, else
    from the disk cache (keyed by the model file's content and the compile settings), else
    compiled (~1 s) and stored."""
    path = model_path(cfg.model)
    try:
        model_bytes = path.read_bytes()
    except OSError:
        return CompiledModel(load_model(cfg.model), cfg.cruise_speed, cfg.compile_max_nodes)
    key = _surface_key(cfg, model_bytes)
    if key in _COMPILED:
        return _COMPILED[key]
    model = load_model(cfg.model)
    compiled = None
    cached = cache_dir / f"{key}.npz" if cache_dir is not None else None
    if cached is not None and cached.is_file():
        try:
            with np.load(cached) as tables:
                compiled = CompiledModel.restore(model, cfg.cruise_speed, dict(tables))
        except (OSError, ValueError, KeyError) as exc:  # a damaged file: compile again
            log.warning("compiled surface %s unreadable (%s): compiling", cached, exc)
    if compiled is None:
        compiled = CompiledModel(model, cfg.cruise_speed, max_nodes=cfg.compile_max_nodes)
        if cached is not None:
            _store(cached, compiled)
    _COMPILED[key] = compiled
    return compiled


def _store(path: Path, compiled: CompiledModel) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez(tmp, **compiled.tables())
        os.replace(tmp, path)  # atomic: a reader never sees half a file
    except OSError as exc:
        log.warning("cannot cache the compiled surface in %s: %s", path.parent, exc)


def build_evaluator(
    cfg: ControlConfig, model: FuzzyModel | None = None, cache_dir: Path | None = None
) -> FuzzyEvaluator:
    """The configured evaluator. A compiled model file is compiled once (in memory for the
    process, on disk under ``cache_dir``, default :func:`surface_cache_dir`, when
    ``[control] compile_cache`` is on): a restart, a re-engaged loop or a SITL calibration
    pass then costs nothing (~1 s each otherwise)."""
    if model is None and cfg.evaluation == "compiled":
        if cache_dir is None and cfg.compile_cache:
            cache_dir = surface_cache_dir()
        return _compiled(cfg, cache_dir)
    model = model if model is not None else load_model(cfg.model)
    if cfg.evaluation == "exact":
        from beesight.control.exact import (
            ExactModel,  # scikit-fuzzy's control API: networkx, ~40 MB
        )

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
        self.frontal = FrontalStage(cfg.frontal)

    def reset(self) -> None:
        self._forward_m_s = self._right_m_s = 0.0
        self._last_t_s = None
        self.frontal.reset()

    def step(
        self,
        rf: RegionFlow | None,
        timestamp_s: float,
        height_m: float | None = None,
        course: Course | None = None,
        pose: Pose | None = None,
    ) -> ControlDecision:
        """``course``: a mission leg (see :class:`Course`): the frontal stage pulls the vehicle
        back to its line when the way is clear, and the forward speed slows into the target
        (braking at ``ARRIVAL_BRAKING_M_S2`` to stop on it). ``pose``: the autopilot's local
        position and heading, for the frontal stage's map (None: it dead-reckons)."""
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
            commanded = (self._forward_m_s, self._right_m_s)
            self.frontal.observe(rf, timestamp_s, height_m, commanded, pose)
            forward, right, guard = self.frontal.shape(
                forward, right, guard, rf, dt_s if math.isfinite(dt_s) else 0.0, course
            )
        easing = cfg.frontal.enabled and forward < 0.0  # the stage eases back this frame
        if course is not None:
            forward = min(forward, math.sqrt(2.0 * ARRIVAL_BRAKING_M_S2 * course.to_go_m))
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
        # never backwards, but for the frontal stage's bounded retreat from something coming
        # and its easing back to the stop distance while it slides along what is ahead
        # (only while the stage asks for it this frame: no smoothed leftover of a retreat)
        backward = 0.0
        if cfg.frontal.enabled and guard is Guard.RETREATING:
            backward = cfg.frontal.retreat_speed_m_s
        elif easing and guard in (Guard.EVADING_AHEAD, Guard.REMEASURING):
            backward = min(KEEP_BACK_M_S, cfg.frontal.retreat_speed_m_s)
        forward = min(sp.max_forward_m_s, max(-backward, forward))
        right = clamp(right, sp.max_lateral_m_s)
        self._forward_m_s, self._right_m_s, self._last_t_s = forward, right, timestamp_s
        down = altitude_down_m_s(height_m, cfg.altitude)
        setpoint = VelocitySetpoint(forward, right, down, 0.0, timestamp_s)
        return ControlDecision(setpoint, fuzzy, guard)
