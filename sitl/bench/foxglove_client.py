"""A Foxglove WebSocket client as Foxglove Studio is one (the ws-protocol spec,
github.com/foxglove/ws-protocol/docs/spec.md): advertise -> subscribe -> binary message data
(opcode 1, subscription id u32 LE, log time u64 LE, payload), decoded with the schema the
server advertised (protobuf FileDescriptorSet in base64, or JSON)."""

from __future__ import annotations

import base64
import json
import struct
import time
from collections import defaultdict

from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory
from websockets.sync.client import connect

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01


def receive(url: str, topics: list[str], seconds: float, timeout_s: float = 30.0) -> dict:
    """Subscribe to ``topics`` for ``seconds`` once all are advertised; returns
    {topic: [(log_time_ns, decoded message), ...]} and the advertised channels."""
    received: dict[str, list] = defaultdict(list)
    channels: dict[int, dict] = {}
    decoders, subs = {}, {}
    with connect(url, subprotocols=SUBPROTOCOLS, open_timeout=10, max_size=None) as ws:
        deadline = time.monotonic() + timeout_s
        end = None
        while time.monotonic() < (end or deadline):
            try:
                raw = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg.get("op") == "advertise":
                    for ch in msg["channels"]:
                        channels[ch["id"]] = ch
                    wanted = [c for c in channels.values() if c["topic"] in topics]
                    new = [c for c in wanted if c["id"] not in {v["id"] for v in subs.values()}]
                    if new:
                        base = len(subs) + 1
                        for k, c in enumerate(new):
                            subs[base + k] = c
                            decoders[base + k] = _decoder(c)
                        ws.send(
                            json.dumps(
                                {
                                    "op": "subscribe",
                                    "subscriptions": [
                                        {"id": base + k, "channelId": c["id"]}
                                        for k, c in enumerate(new)
                                    ],
                                }
                            )
                        )
                    if end is None and {c["topic"] for c in subs.values()} >= set(topics):
                        end = time.monotonic() + seconds
                continue
            if raw[0] != MESSAGE_DATA:
                continue
            sub_id, log_time = struct.unpack_from("<IQ", raw, 1)
            if sub_id in subs:
                received[subs[sub_id]["topic"]].append((log_time, decoders[sub_id](raw[13:])))
    return {"messages": dict(received), "channels": list(channels.values())}


def _decoder(channel: dict):
    if channel["encoding"] == "json":
        return json.loads
    schema = Schema(
        id=channel["id"],
        name=channel["schemaName"],
        encoding=channel.get("schemaEncoding", "protobuf"),
        data=base64.b64decode(channel["schema"]),
    )
    return DecoderFactory().decoder_for("protobuf", schema)


def watch(url: str, give_up_s: float = 60.0) -> dict:
    """A viewer attached for the whole flight: connects as soon as the server is up,
    subscribes to every channel advertised, counts messages and bytes until the server
    goes; {"messages": n, "bytes": n, "images": n, "seconds": s}."""
    deadline = time.monotonic() + give_up_s
    while True:
        try:
            ws = connect(url, subprotocols=SUBPROTOCOLS, open_timeout=2, max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    counts = {"messages": 0, "bytes": 0, "images": 0, "seconds": 0.0}
    subscribed: set[int] = set()
    image_subs: set[int] = set()
    t0 = time.monotonic()
    with ws:
        try:
            for raw in ws:
                if isinstance(raw, str):
                    msg = json.loads(raw)
                    if msg.get("op") != "advertise":
                        continue
                    new = [c for c in msg["channels"] if c["id"] not in subscribed]
                    subscribed |= {c["id"] for c in new}
                    image_subs |= {c["id"] for c in new if c["topic"].endswith("/image")}
                    subs = [{"id": c["id"], "channelId": c["id"]} for c in new]
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif raw[0] == MESSAGE_DATA:
                    sub_id = struct.unpack_from("<I", raw, 1)[0]
                    counts["messages"] += 1
                    counts["bytes"] += len(raw)
                    counts["images"] += sub_id in image_subs
        except Exception:  # the server stopping ends the watch
            pass
    counts["seconds"] = time.monotonic() - t0
    return counts
