"""Hostile input: fuzzed MAVLink receive paths, config and world loaders, bad frames."""

import socket
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from beesight.companion.mavlink.dialect import mavlink
from beesight.config.errors import BeesightError
from beesight.config.schema import from_table
from beesight.sitl.autopilot.ardupilot import SimAutopilot
from beesight.sitl.autopilot.mavlink_server import UdpServerLink
from beesight.sitl.vehicle.simulated import SimVehicle
from beesight.vision.config import VisionConfig
from beesight.vision.pipeline import VisionPipeline
from beesight.vision.types import CameraIntrinsics, Frame


def _valid_packets() -> list[bytes]:
    """Well-formed packets a ground station sends, each from a fresh encoder."""
    gcs = mavlink.MAVLink(None, 255, 190)
    return [
        gcs.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(gcs),
        gcs.set_position_target_local_ned_encode(
            0, 1, 1, 9, 0x05C7, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0
        ).pack(gcs),
        gcs.heartbeat_encode(6, 8, 0, 0, 0).pack(gcs),
        gcs.set_mode_encode(1, 1, 4).pack(gcs),
        gcs.request_data_stream_encode(1, 1, 0, 10, 1).pack(gcs),
    ]


VALID = _valid_packets()


@pytest.fixture(scope="module")
def autopilot():
    v = SimVehicle()
    ap = SimAutopilot(v, ready_after_s=0.0)
    return ap


def _mutations():
    raw = st.binary(max_size=300)
    mutated = st.tuples(
        st.sampled_from(VALID),
        st.lists(st.tuples(st.integers(0, 299), st.integers(0, 255)), max_size=6),
    ).map(lambda t: bytes(_flip(bytearray(t[0]), t[1])))
    return st.one_of(raw, mutated)


def _flip(buf, edits):
    for i, b in edits:
        if buf:
            buf[i % len(buf)] = b
    return buf


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(datagrams=st.lists(_mutations(), min_size=1, max_size=8))
def test_autopilot_receive_path_survives_anything(autopilot, datagrams):
    parser = mavlink.MAVLink(None, 0, 0)
    parser.robust_parsing = True
    for d in datagrams:
        try:
            msgs = parser.parse_buffer(d) or []
        except Exception:  # the server counts these as decode errors and goes on
            continue
        for m in msgs:
            if m.get_type() != "BAD_DATA":
                autopilot.handle(m)  # must never raise
    autopilot.tick()
    autopilot.outbox.clear()


def test_udp_endpoint_parses_a_flood_of_garbage():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    link = UdpServerLink("127.0.0.1", port, 1, 1)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = np.random.default_rng(0)
    seen = []

    def drain():
        while (m := link.recv_msg()) is not None:
            seen.append(m.get_type())

    for i in range(500):
        junk = rng.integers(0, 256, int(rng.integers(1, 280)), dtype=np.uint8).tobytes()
        tx.sendto(junk, ("127.0.0.1", port))
        if i % 20 == 0:
            drain()  # as the server's poll does every tick
    tx.sendto(VALID[0], ("127.0.0.1", port))
    time.sleep(0.05)
    drain()
    assert "COMMAND_LONG" in seen, "the valid packet still gets through"
    assert len(link._alive) == 1, "garbage never makes a peer; the valid sender does"
    tx.close()
    link.close()


@settings(max_examples=200, deadline=None)
@given(
    table=st.recursive(
        st.one_of(st.integers(), st.floats(allow_nan=True), st.text(max_size=8), st.booleans()),
        lambda children: st.one_of(
            st.lists(children, max_size=4),
            st.dictionaries(
                st.sampled_from(
                    [
                        "preprocess",
                        "flow",
                        "regions",
                        "method",
                        "rows",
                        "trim_count",
                        "alpha",
                        "lucas_kanade",
                        "x",
                    ]
                ),
                children,
                max_size=4,
            ),
        ),
        max_leaves=12,
    )
)
def test_config_loader_raises_only_its_own_errors(table):
    if not isinstance(table, dict):
        table = {"flow": table}
    try:
        from_table(VisionConfig, table, source="fuzz.toml", base=VisionConfig())
    except BeesightError as exc:  # refused: by name, the file and what in it
        assert "fuzz.toml" in str(exc), str(exc)


@settings(max_examples=150, deadline=None)
@given(
    table=st.dictionaries(
        st.sampled_from(
            [
                "name",
                "walls",
                "boxes",
                "cylinders",
                "materials",
                "start",
                "goal",
                "lighting",
                "ground",
                "ceiling",
                "zz",
            ]
        ),
        st.one_of(
            st.text(max_size=5),
            st.integers(-5, 5),
            st.lists(
                st.dictionaries(
                    st.sampled_from(
                        [
                            "from_ne_m",
                            "to_ne_m",
                            "height_m",
                            "center_ne_m",
                            "size_m",
                            "radius_m",
                            "material",
                            "motion",
                            "label",
                        ]
                    ),
                    st.one_of(
                        st.lists(st.floats(-50, 50), max_size=3),
                        st.floats(),
                        st.text(max_size=4),
                        st.dictionaries(
                            st.sampled_from(["kind", "speed_m_s", "waypoints_ne_m"]),
                            st.one_of(st.text(max_size=9), st.floats()),
                        ),
                    ),
                    max_size=5,
                ),
                max_size=3,
            ),
            st.dictionaries(st.text(max_size=4), st.integers()),
        ),
        max_size=6,
    )
)
def test_world_loader_raises_only_its_own_errors(table):
    from beesight.sitl.world.files import parse_world

    try:
        parse_world(table, "fuzz_world.toml")
    except BeesightError as exc:  # refused: by name, the file and what in it
        assert "fuzz_world.toml" in str(exc), str(exc)


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((100, 160, 3), np.uint8),  # size change
        np.zeros((200, 320, 3), np.float64),  # wrong type
        np.zeros((200, 320, 2), np.uint8),  # wrong channels
        np.full((200, 320, 3), 255, np.uint8),  # saturated content is fine, not an error
    ],
)
def test_bad_frames_mid_stream(bad):
    pipe = VisionPipeline(VisionConfig(), CameraIntrinsics.from_hfov(320, 200, 90))
    good = np.random.default_rng(1).integers(0, 255, (200, 320, 3), dtype=np.uint8)
    pipe.process(Frame(good, 0.0))
    if bad.dtype == np.uint8 and bad.shape == good.shape:
        assert pipe.process(Frame(bad, 0.1)) is not None
        return
    with pytest.raises(BeesightError):
        pipe.process(Frame(bad, 0.1))
    assert pipe.process(Frame(good, 0.2)) is not None


def test_companion_link_ignores_foreign_ids_and_survives_garbage():
    from beesight.companion.mavlink.link import MavlinkLink
    from beesight.companion.settings import LinkConfig
    from beesight.sitl.flights.ports import free_port

    port = free_port()
    link = MavlinkLink.open(f"udpin:127.0.0.1:{port}", LinkConfig())
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other = mavlink.MAVLink(None, 7, 1)  # not the configured autopilot (system 1)
    tx.sendto(other.heartbeat_encode(2, 3, 0x81, 4, 4).pack(other), ("127.0.0.1", port))
    rng = np.random.default_rng(5)
    for _ in range(200):
        tx.sendto(
            rng.integers(0, 256, int(rng.integers(1, 200)), dtype=np.uint8).tobytes(),
            ("127.0.0.1", port),
        )
    ours = mavlink.MAVLink(None, 1, 1)
    tx.sendto(ours.heartbeat_encode(2, 3, 0x81, 4, 4).pack(ours), ("127.0.0.1", port))
    time.sleep(0.1)
    for _ in range(50):
        link.poll()
    assert link.counters["foreign"] >= 1
    assert link.state.mode == "GUIDED" and link.state.armed, "ours was understood"
    tx.close()
    link.close()
