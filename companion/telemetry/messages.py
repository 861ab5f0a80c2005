"""Foxglove telemetry: each processed frame on typed channels, into an MCAP file and, with
``fly --live``, a Foxglove WebSocket server (both sinks of the foxglove-sdk).

Images, annotations, transforms and log lines use the foxglove.* protobuf schemas that
Foxglove's Image, 3D and Log panels read; the scalar series are JSON with a JSON schema
(Plot and State Transitions panels). Times are the loop clock's, offset to the Unix epoch."""

from __future__ import annotations

import logging
import math

import cv2
import foxglove
import numpy as np
from foxglove.channels import (
    CompressedImageChannel,
    FrameTransformsChannel,
    ImageAnnotationsChannel,
    LogChannel,
)
from foxglove.messages import (
    Color,
    CompressedImage,
    FrameTransform,
    FrameTransforms,
    ImageAnnotations,
    Log,
    LogLevel,
    Point2,
    PointsAnnotation,
    PointsAnnotationType,
    Quaternion,
    TextAnnotation,
    Timestamp,
    Vector3,
)

from beesight.companion.loop.events import FrameEvent
from beesight.companion.loop.flight_log import (
    FRONTAL_COLUMNS,
    flow_columns,
    frontal_columns,
    vehicle_columns,
)
from beesight.companion.telemetry.layout import (
    FRAME_BODY,
    FRAME_ODOM,
    TOPIC_CONTROL,
    TOPIC_FLOW,
    TOPIC_FRONTAL,
    TOPIC_IMAGE,
    TOPIC_LOG,
    TOPIC_REGIONS,
    TOPIC_SETPOINT,
    TOPIC_TF,
    TOPIC_VEHICLE,
)
from beesight.vision.config import RegionsConfig
from beesight.vision.frames import flu_from_ned, flu_quaternion_from_ned_yaw
from beesight.vision.regions import column_bounds


def _object_schema(title: str, numbers: tuple[str, ...], strings: tuple[str, ...] = ()) -> dict:
    props = {n: {"type": ["number", "null"]} for n in numbers}
    props |= {s: {"type": "string"} for s in strings}
    return {"title": title, "type": "object", "properties": props}


REGIONS_SCHEMA = _object_schema(
    "beesight.RegionFlow",
    ("left", "middle", "right", "conf_left", "conf_middle", "conf_right"),
)
CONTROL_SCHEMA = _object_schema(
    "beesight.Decision",
    ("angle", "speed", "frame", "latency_ms"),
    ("phase", "guard", "reason", "mode"),
)
SETPOINT_SCHEMA = _object_schema(
    "beesight.VelocitySetpoint", ("forward_m_s", "right_m_s", "down_m_s", "yaw_rate_rad_s")
)
FRONTAL_SCHEMA = _object_schema("beesight.FrontalEvidence", FRONTAL_COLUMNS)
VEHICLE_SCHEMA = _object_schema(
    "beesight.VehicleState",
    ("north_m", "east_m", "down_m", "vn_m_s", "ve_m_s", "vd_m_s", "yaw_rad"),
)
_GREEN = Color(r=0.1, g=0.9, b=0.2, a=1.0)
_RED = Color(r=0.9, g=0.2, b=0.1, a=1.0)
_YELLOW = Color(r=1.0, g=0.85, b=0.1, a=1.0)


class _Channels:
    """One set of the beesight channels in one foxglove Context (one per sink kind)."""

    def __init__(self, context: foxglove.Context) -> None:
        self.image = CompressedImageChannel(TOPIC_IMAGE, context=context)
        self.flow = ImageAnnotationsChannel(TOPIC_FLOW, context=context)
        self.regions = foxglove.Channel(TOPIC_REGIONS, schema=REGIONS_SCHEMA, context=context)
        self.control = foxglove.Channel(TOPIC_CONTROL, schema=CONTROL_SCHEMA, context=context)
        self.setpoint = foxglove.Channel(TOPIC_SETPOINT, schema=SETPOINT_SCHEMA, context=context)
        self.vehicle = foxglove.Channel(TOPIC_VEHICLE, schema=VEHICLE_SCHEMA, context=context)
        self.frontal = foxglove.Channel(TOPIC_FRONTAL, schema=FRONTAL_SCHEMA, context=context)
        self.tf = FrameTransformsChannel(TOPIC_TF, context=context)
        self.log = LogChannel(TOPIC_LOG, context=context)


def _stamp(t_ns: int) -> Timestamp:
    return Timestamp(sec=t_ns // 1_000_000_000, nsec=t_ns % 1_000_000_000)


def flu_yaw_quaternion(yaw_rad: float) -> Quaternion:
    x, y, z, w = flu_quaternion_from_ned_yaw(yaw_rad)
    return Quaternion(x=x, y=y, z=z, w=w)


def flu_vector(position_ned_m) -> Vector3:
    x, y, z = flu_from_ned(*position_ned_m)
    return Vector3(x=x, y=y, z=z)


def _polyline(stamp: Timestamp, kind, xy, color: Color) -> PointsAnnotation:
    """Image points ``xy`` (px) drawn as ``kind`` (a line list, a closed loop) in ``color``."""
    points = [Point2(x=x, y=y) for x, y in xy]
    return PointsAnnotation(
        timestamp=stamp, type=kind, points=points, outline_color=color, thickness=1.0
    )


class Telemetry:
    """A frame listener writing every processed frame to one foxglove Context.

    ``image_every``: one camera image (and its annotations) in so many frames; ``image_scale``:
    the image downscaled by it (a live link's budget); ``max_arrows``: flow vectors drawn."""

    def __init__(
        self,
        context: foxglove.Context,
        regions: RegionsConfig,
        epoch_offset_s: float,
        image_every: int = 1,
        image_scale: float = 1.0,
        max_arrows: int = 64,
        jpeg_quality: int = 80,
    ) -> None:
        self.context = context
        self.ch = _Channels(context)
        self.regions = regions
        self.epoch_offset_s = epoch_offset_s
        self.image_every = max(1, image_every)
        self.image_scale = image_scale
        self.max_arrows = max_arrows
        self.jpeg_quality = jpeg_quality
        self._frames = 0
        self._last_ns = 0

    def ns(self, t_s: float) -> int:
        """Epoch nanoseconds, never going back (a mission's legs share the clock)."""
        self._last_ns = max(self._last_ns + 1, int((t_s + self.epoch_offset_s) * 1e9))
        return self._last_ns

    def on_frame(self, event: FrameEvent) -> None:
        t = self.ns(event.capture_s)
        self._frames += 1
        due = event.gray is not None and (self._frames - 1) % self.image_every == 0
        if due and (self.ch.image.has_sinks() or self.ch.flow.has_sinks()):
            self._image(event, t)
        self._series(event, t)

    def _image(self, event: FrameEvent, t: int) -> None:
        gray, k = event.gray, self.image_scale
        if k != 1.0:
            gray = cv2.resize(gray, None, fx=k, fy=k, interpolation=cv2.INTER_AREA)
        ok, jpeg = cv2.imencode(".jpg", gray, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        stamp = _stamp(t)
        if ok:
            self.ch.image.log(
                CompressedImage(
                    timestamp=stamp, frame_id="camera", data=jpeg.tobytes(), format="jpeg"
                ),
                log_time=t,
            )
        h, w = event.gray.shape[:2]
        self.ch.flow.log(self._annotations(event, stamp, h * k, w * k, k), log_time=t)

    def _annotations(self, event: FrameEvent, stamp, h: float, w: float, k: float):
        """The flow as line segments (green tracked, red lost), the L/M/R boxes and values."""
        points: list[PointsAnnotation] = []
        field = event.field
        if field is not None and len(field.points_xy_px):
            idx = np.linspace(0, len(field.points_xy_px) - 1, self.max_arrows).astype(int)
            idx = np.unique(idx)
            p = field.points_xy_px[idx] * k
            q = p + field.flow_px_s[idx] * field.dt_s * 3 * k
            finite = np.isfinite(q).all(axis=1)
            for valid, color in ((True, _GREEN), (False, _RED)):
                sel = finite & (field.valid[idx] == valid)
                seg = np.stack([p[sel], q[sel]], axis=1).reshape(-1, 2).tolist()
                if seg:
                    points.append(_polyline(stamp, PointsAnnotationType.LineList, seg, color))
        y0, y1 = self.regions.rows[0] * h, self.regions.rows[1] * h - 1
        edges = [e * k for e in column_bounds(int(w / k), self.regions.split_fractions)]
        box = [(0.0, y0), (w - 1, y0), (w - 1, y1), (0.0, y1)]
        lines = [(float(x), float(y)) for x in edges[1:-1] for y in (y0, y1)]
        points.append(_polyline(stamp, PointsAnnotationType.LineLoop, box, _YELLOW))
        points.append(_polyline(stamp, PointsAnnotationType.LineList, lines, _YELLOW))
        texts = []
        rf = event.region_flow
        if rf is not None:
            for i, st in enumerate((rf.left, rf.middle, rf.right)):
                texts.append(
                    TextAnnotation(
                        timestamp=stamp,
                        position=Point2(x=float(edges[i]) + 3, y=y0 + 12),
                        text=f"{'LMR'[i]} {st.scaled:.1f}",
                        font_size=11.0,
                        text_color=_YELLOW,
                    )
                )
        return ImageAnnotations(points=points, texts=texts)

    def _series(self, event: FrameEvent, t: int) -> None:
        rf, d, sp = event.region_flow, event.decision, event.setpoint
        if rf is not None:
            self.ch.regions.log(flow_columns(rf), log_time=t)  # frames.csv's columns
        fz = d.fuzzy
        self.ch.control.log(
            {
                "angle": None if fz is None else fz.angle,
                "speed": None if fz is None else fz.speed,
                "frame": event.index,
                "latency_ms": event.latency_ms,
                "phase": event.phase,
                "guard": d.guard.value,
                "reason": event.reason.value,
                "mode": event.mode,
            },
            log_time=t,
        )
        if event.frontal is not None:  # frames.csv's columns; JSON has no inf: null
            values = frontal_columns(event.frontal).items()
            self.ch.frontal.log({k: v if math.isfinite(v) else None for k, v in values}, log_time=t)
        if sp is not None:
            self.ch.setpoint.log(
                {
                    "forward_m_s": sp.forward_m_s,
                    "right_m_s": sp.right_m_s,
                    "down_m_s": sp.down_m_s,
                    "yaw_rate_rad_s": sp.yaw_rate_rad_s,
                },
                log_time=t,
            )
        if event.position_ned_m is not None and event.velocity_ned_m_s is not None:
            n, e, down = event.position_ned_m
            yaw = event.yaw_rad or 0.0
            self.ch.vehicle.log(vehicle_columns(event), log_time=t)  # frames.csv's columns
            self.ch.tf.log(
                FrameTransforms(
                    transforms=[
                        FrameTransform(
                            timestamp=_stamp(t),
                            parent_frame_id=FRAME_ODOM,
                            child_frame_id=FRAME_BODY,
                            translation=flu_vector((n, e, down)),
                            rotation=flu_yaw_quaternion(yaw),
                        )
                    ]
                ),
                log_time=t,
            )

    def log_line(self, record: logging.LogRecord, t_s: float) -> None:
        level = {
            logging.DEBUG: LogLevel.Debug,
            logging.INFO: LogLevel.Info,
            logging.WARNING: LogLevel.Warning,
            logging.ERROR: LogLevel.Error,
        }.get(record.levelno, LogLevel.Fatal if record.levelno > 40 else LogLevel.Info)
        t = self.ns(t_s)
        self.ch.log.log(
            Log(
                timestamp=_stamp(t),
                level=level,
                message=record.getMessage(),
                name=record.name,
                file=record.pathname,
                line=record.lineno,
            ),
            log_time=t,
        )
