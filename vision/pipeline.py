"""The per-frame vision path: frame -> preprocess -> flow -> derotation -> L/M/R regions."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from beesight.config.errors import FrameError, FrameSizeChangedError
from beesight.vision.ahead import surface_points
from beesight.vision.calibration import CameraModel, PointUndistorter, pinhole
from beesight.vision.config import VisionConfig
from beesight.vision.derotation import Derotator, check_rates
from beesight.vision.flow import FlowMethod, make_flow_method
from beesight.vision.preprocess import Preprocessed, Preprocessor, check_image, texture_profile
from beesight.vision.regions import RegionSplitter
from beesight.vision.translation import CameraVelocity, check_velocity, forward_only_flow
from beesight.vision.types import BodyRates, CameraIntrinsics, FlowField, Frame, RegionFlow


class FlowEstimator:
    """Turns successive enhanced images into :class:`FlowField` values in px/s.

    Holds the previous image and its timestamp; the first image yields ``None`` (no flow yet).
    A rejected input (bad time) leaves the held state as it was.
    """

    def __init__(self, method: FlowMethod) -> None:
        self.method = method
        self._prev: np.ndarray | None = None
        self._prev_t_s = 0.0

    def reset(self) -> None:
        self._prev = None

    def update(self, image: np.ndarray, timestamp_s: float) -> FlowField | None:
        prev, prev_t = self._prev, self._prev_t_s
        if prev is not None:
            dt_s = timestamp_s - prev_t
            if not dt_s > 0.0:
                raise FrameError(
                    f"frame timestamps must increase: {timestamp_s:.6f} s after {prev_t:.6f} s"
                )
        self._prev, self._prev_t_s = image, timestamp_s
        if prev is None:
            return None
        disp = self.method.displacement(prev, image)
        inv_dt = np.float32(1.0 / dt_s)
        return FlowField(
            points_xy_px=disp.points_xy_px,
            flow_px_s=disp.disp_px * inv_dt,
            valid=disp.valid,
            dt_s=dt_s,
            timestamp_s=timestamp_s,
            image_size_hw=(int(image.shape[0]), int(image.shape[1])),
        )


class VisionPipeline:
    """Stateful, I/O-free: feed frames in time order, get :class:`RegionFlow` per frame pair.

    ``camera``: the lens model of the incoming frames (or pinhole intrinsics); it is rescaled
    to the working resolution, where a distorted lens's sample points are undistorted before
    derotation, sidestep compensation and the regions.
    """

    def __init__(self, config: VisionConfig, camera: CameraModel | CameraIntrinsics) -> None:
        self.config = config
        self.camera = camera if isinstance(camera, CameraModel) else pinhole(camera)
        self.preprocessor = Preprocessor(config.preprocess)
        self.estimator = FlowEstimator(make_flow_method(config.flow))
        self.splitter = RegionSplitter(config.regions)
        self._input_shape: tuple[int, int] | None = None
        self._derotator: Derotator | None = None
        self._undistorter: PointUndistorter | None = None
        self.last_preprocessed: Preprocessed | None = None
        self.last_field: FlowField | None = None

    @property
    def method_name(self) -> str:
        return self.estimator.method.name

    def reset(self) -> None:
        """Forget the stream (e.g. after a camera reconnect or a deliberate size change)."""
        self.estimator.reset()
        self._input_shape = None
        self.last_preprocessed = self.last_field = None

    def _check_stream(self, frame: Frame) -> tuple[int, int]:
        if not isinstance(frame, Frame):
            raise FrameError(f"expected a Frame; got {type(frame).__name__}")
        shape = check_image(frame.image).shape[:2]
        if not isinstance(frame.timestamp_s, int | float) or not math.isfinite(frame.timestamp_s):
            raise FrameError(f"frame timestamp must be a finite number; got {frame.timestamp_s!r}")
        if self._input_shape is not None and shape != self._input_shape:
            raise FrameSizeChangedError(
                f"frame size changed mid-stream from {self._input_shape[1]}x{self._input_shape[0]}"
                f" to {shape[1]}x{shape[0]} px; call reset() to start a new stream"
            )
        if shape != self._input_shape:
            # the model's size and the frame's may differ (scaled), their aspect may not
            self.camera.check_size(shape[1], shape[0])
        return shape

    def _geometry_for(self, working_hw: tuple[int, int]) -> Derotator:
        """The camera at the working size: its derotator and, for a distorted lens, the point
        undistorter and the flow method's sample points (set before the first flow)."""
        d = self._derotator
        if d is None or (d.intrinsics.height_px, d.intrinsics.width_px) != working_hw:
            model = self.camera.scaled_to(working_hw[1], working_hw[0])
            d = self._derotator = Derotator(model.intrinsics)
            u = self._undistorter = PointUndistorter(model) if model.distorted else None
            method = self.estimator.method
            method.sample_at(
                None if u is None else u.sample_points(method.sample_grid(working_hw), working_hw)
            )
        return d

    def process(
        self, frame: Frame, rates: BodyRates | None = None, velocity: CameraVelocity | None = None
    ) -> RegionFlow | None:
        """Region flow between the previous frame and ``frame``; ``None`` for the first frame.

        ``rates``: mean body rates over the interval (from ATTITUDE); used when derotation is
        enabled. Raises FrameError or RatesError for bad input, keeping the previous frame.
        """
        shape = self._check_stream(frame)
        if rates is not None:
            check_rates(rates)
        if velocity is not None:
            check_velocity(velocity)
        pre = self.preprocessor(frame.image)
        derotator = self._geometry_for(pre.enhanced.shape[:2])
        field = self.estimator.update(pre.enhanced, float(frame.timestamp_s))
        self._input_shape = shape
        self.last_preprocessed = pre
        if field is None:
            return None
        if self._undistorter is not None:
            field = self._undistorter(field)
        derotated = self.config.derotation.enabled and rates is not None
        if derotated:
            field = derotator(field, rates)
        ahead = (
            surface_points(field, derotator.intrinsics, velocity)
            if derotated and velocity is not None
            else None
        )
        compensated = self.config.sidestep_compensation.enabled and velocity is not None
        if compensated:
            field = forward_only_flow(field, derotator.intrinsics, velocity)
        self.last_field = field
        profile = texture_profile(pre.gray, self.config.regions.confidence_rows)
        rf = self.splitter(field, profile, derotated=derotated)
        if velocity is not None:
            rf = replace(rf, forward_m_s=float(velocity.forward_m_s), ahead=ahead)
        return rf
