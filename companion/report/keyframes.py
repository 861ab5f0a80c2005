"""Camera frames at the report's key moments, out of the run's ``flight.mcap``: the JPEG the
companion logged, with the flow vectors and L/M/R boxes of its image annotations drawn over."""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from beesight.companion.report.verdict import Moment
from beesight.companion.telemetry.layout import TOPIC_CONTROL, TOPIC_FLOW, TOPIC_IMAGE

UPSCALE = 2
_LINE_LIST, _LINE_LOOP = 4, 2  # foxglove.PointsAnnotationType


@dataclass(frozen=True)
class KeyFrame:
    moment: Moment
    frame: int
    jpeg_base64: str


def _colour(c) -> tuple[int, int, int]:
    return int(255 * c.b), int(255 * c.g), int(255 * c.r)


def _draw(jpeg: bytes, ann) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    k = UPSCALE
    img = cv2.resize(img, None, fx=k, fy=k, interpolation=cv2.INTER_NEAREST)
    if ann is None:
        return img
    for p in ann.points:
        pts = [(int(q.x * k), int(q.y * k)) for q in p.points]
        colour = _colour(p.outline_color)
        if p.type == _LINE_LIST:
            for a, b in zip(pts[::2], pts[1::2], strict=False):
                cv2.arrowedLine(img, a, b, colour, 1, cv2.LINE_AA, tipLength=0.3)
        elif p.type == _LINE_LOOP:
            cv2.polylines(img, [np.array(pts, np.int32)], True, colour, 1)
    for text in ann.texts:
        org = (int(text.position.x * k), int(text.position.y * k))
        cv2.putText(img, text.text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, text.text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.5, _colour(text.text_color), 1)
    return img


def key_frames(
    mcap: Path | None, t_s: np.ndarray, frame_index: np.ndarray, moments: list[Moment]
) -> list[KeyFrame]:
    """One frame per moment (the processed frame nearest it), deduplicated; none without an
    MCAP. ``t_s`` and ``frame_index``: frames.csv's time and frame columns."""
    if mcap is None or len(t_s) == 0:
        return []
    wanted: dict[int, Moment] = {}
    for m in moments:
        i = int(np.clip(np.searchsorted(t_s, m.t_s), 0, len(t_s) - 1))
        wanted.setdefault(int(frame_index[i]), m)
    decoder = DecoderFactory()
    with open(mcap, "rb") as fh:
        reader = make_reader(fh)
        log_time = {}
        for _, _, msg in reader.iter_messages(topics=[TOPIC_CONTROL]):
            frame = int(json.loads(msg.data)["frame"])
            if frame in wanted:
                log_time[msg.log_time] = frame
        images, annotations = {}, {}
        decoders = {}
        for schema, channel, msg in reader.iter_messages(topics=[TOPIC_IMAGE, TOPIC_FLOW]):
            if msg.log_time not in log_time:
                continue
            if channel.id not in decoders:
                decoders[channel.id] = decoder.decoder_for(channel.message_encoding, schema)
            decoded = decoders[channel.id](msg.data)
            target = images if channel.topic == TOPIC_IMAGE else annotations
            target[log_time[msg.log_time]] = decoded
    out = []
    for frame, m in sorted(wanted.items(), key=lambda kv: kv[1].t_s):
        if frame not in images:
            continue
        img = _draw(images[frame].data, annotations.get(frame))
        ok, jpeg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 88])
        if ok:
            out.append(KeyFrame(m, frame, base64.b64encode(jpeg.tobytes()).decode()))
    return out
