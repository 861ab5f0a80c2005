"""The run's MCAP (``flight.mcap``), read back with the ``mcap`` reader as Foxglove would: every
channel present, one camera image per processed frame, timestamps increasing per channel,
protobuf messages that decode with the file's own foxglove.* schemas, JSON messages that
carry what their JSON schemas declare."""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict

import cv2
import numpy as np
import pytest
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from beesight.companion.telemetry import layout as tm
from beesight.sitl.flights.sim import configure, run_sim
from beesight.sitl.flights.truth_log import TOPIC_TRUTH, TOPIC_WORLD

FOXGLOVE = {
    tm.TOPIC_IMAGE: "foxglove.CompressedImage",
    tm.TOPIC_FLOW: "foxglove.ImageAnnotations",
    tm.TOPIC_TF: "foxglove.FrameTransforms",
    tm.TOPIC_LOG: "foxglove.Log",
    TOPIC_WORLD: "foxglove.SceneUpdate",
    TOPIC_TRUTH: "foxglove.FrameTransforms",
}
JSON = (tm.TOPIC_REGIONS, tm.TOPIC_CONTROL, tm.TOPIC_SETPOINT, tm.TOPIC_VEHICLE, tm.TOPIC_FRONTAL)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mcap")
    cfg = configure(None, "pillars", "center_flying_speed", None, 2)
    run_sim(cfg, out, duration_s=8.0, progress=False)
    return out


class JsonDecoders(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


def read(path):
    by_topic = defaultdict(list)
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory(), JsonDecoders()])
        summary = reader.get_summary()
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            by_topic[channel.topic].append((schema, message, decoded))
    return summary, by_topic


def test_every_channel_is_there_with_schemas_foxglove_reads(run):
    summary, by_topic = read(run / tm.MCAP_FILE)
    topics = {c.topic: c for c in summary.channels.values()}
    assert set(FOXGLOVE) | set(JSON) <= set(topics), sorted(topics)
    for topic, name in FOXGLOVE.items():
        schema = summary.schemas[topics[topic].schema_id]
        assert (schema.name, schema.encoding, topics[topic].message_encoding) == (
            name,
            "protobuf",
            "protobuf",
        )
        assert by_topic[topic], f"no message on {topic}"
    for topic in JSON:
        schema = summary.schemas[topics[topic].schema_id]
        assert schema.encoding == "jsonschema" and topics[topic].message_encoding == "json"
        declared = set(json.loads(schema.data)["properties"])
        for _, _, decoded in by_topic[topic]:
            assert set(decoded) == declared, (topic, decoded)


def test_one_image_per_frame_and_time_goes_forward(run):
    _, by_topic = read(run / tm.MCAP_FILE)
    with open(run / "frames.csv") as fh:
        frames = list(csv.DictReader(fh))
    images = by_topic[tm.TOPIC_IMAGE]
    assert len(images) == len(frames) == len(by_topic[tm.TOPIC_CONTROL])
    assert [int(d["frame"]) for _, _, d in by_topic[tm.TOPIC_CONTROL]] == [
        int(r["frame"]) for r in frames
    ]
    for topic, messages in by_topic.items():
        times = [m.log_time for _, m, _ in messages]
        assert all(b > a for a, b in zip(times, times[1:], strict=False)), topic
    _, _, first = images[0]
    img = cv2.imdecode(np.frombuffer(first.data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert first.format == "jpeg" and img.shape == (200, 320)
    _, _, ann = by_topic[tm.TOPIC_FLOW][len(frames) // 2]
    lines = [p for p in ann.points if len(p.points) and p.type == 4]  # LINE_LIST: the flow
    assert lines and all(0 <= q.x <= 320 for q in ann.points[-1].points)
    assert [t.text[0] for t in ann.texts] == ["L", "M", "R"]
    _, _, tf = by_topic[tm.TOPIC_TF][-1]
    (t,) = tf.transforms
    last = frames[-1]
    assert (t.parent_frame_id, t.child_frame_id) == (tm.FRAME_ODOM, tm.FRAME_BODY)
    assert t.translation.x == pytest.approx(float(last["north_m"]), abs=1e-3)
    assert t.translation.y == pytest.approx(-float(last["east_m"]), abs=1e-3)


def test_the_frontal_evidence_is_frames_csvs_with_null_for_inf(run):
    """/control/frontal carries frames.csv's evidence columns, frame for frame (JSON has no
    inf: what frames.csv writes as inf is null)."""
    _, by_topic = read(run / tm.MCAP_FILE)
    with open(run / "frames.csv") as fh:
        frames = [r for r in csv.DictReader(fh) if r["ahead_m"] != ""]
    messages = [d for _, _, d in by_topic[tm.TOPIC_FRONTAL]]
    assert len(messages) == len(frames) > 50
    for row, msg in zip(frames, messages, strict=True):
        for k, v in msg.items():
            want = float(row[k])
            assert (v is None) if math.isinf(want) else v == pytest.approx(want, abs=1e-4), k
    assert any(m["map_forward_m"] is not None for m in messages), "the map measured"


def test_the_companions_log_lines_and_the_layout_are_written(run):
    _, by_topic = read(run / tm.MCAP_FILE)
    messages = [d.message for _, _, d in by_topic[tm.TOPIC_LOG]]
    assert any("avoidance ended" in m for m in messages), messages
    layout = json.loads((run / tm.LAYOUT_FILE).read_text())
    assert tm.TOPIC_IMAGE in json.dumps(layout)


def test_mcap_off_writes_none(tmp_path):
    import dataclasses

    cfg = configure(None, "straight_corridor", "center_flying_speed", None, 0)
    comp = dataclasses.replace(cfg.companion, mcap_log=False)
    run_sim(dataclasses.replace(cfg, companion=comp), tmp_path, duration_s=3.0, progress=False)
    assert (tmp_path / "frames.csv").exists() and not (tmp_path / tm.MCAP_FILE).exists()
