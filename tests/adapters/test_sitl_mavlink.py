"""The simulated autopilot over real UDP and TCP sockets, with a pymavlink client."""

import socket
import threading
import time

import pytest

from beesight.companion.mavlink.dialect import mavlink, mavutil
from beesight.sitl.config import load_sim_config
from beesight.sitl.flights.ports import free_port
from beesight.sitl.flights.runner import SitlRunner
from beesight.sitl.world.files import load_world


@pytest.fixture
def sitl(tmp_path):
    udp, tcp = free_port(), free_port(socket.SOCK_STREAM)
    runner = SitlRunner(
        load_world("straight_corridor"),
        load_sim_config(),
        tmp_path / "sitl.tlog",
        [f"udpin:127.0.0.1:{udp}", f"tcpin:127.0.0.1:{tcp}"],
    )
    stop = threading.Event()
    thread = threading.Thread(
        target=runner.run, kwargs={"speedup": 4.0, "should_stop": stop.is_set}
    )
    thread.start()
    yield runner, udp, tcp
    stop.set()
    thread.join(timeout=10)
    runner.close()


class Client:
    """A pymavlink client that keeps every message it receives, so nothing is missed."""

    def __init__(self, url):
        self.c = mavutil.mavlink_connection(url, source_system=255, source_component=190)
        self.c.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self.history = []
        self.cursor = 0

    def _pump(self, timeout):
        m = self.c.recv_match(blocking=True, timeout=timeout)
        if m is not None and m.get_type() != "BAD_DATA":
            self.history.append(m)
        return m

    def wait(self, kind, timeout=5.0, cond=lambda m: True):
        """The first ``kind`` message satisfying ``cond`` after the cursor; moves past it."""
        deadline = time.monotonic() + timeout
        while True:
            for i in range(self.cursor, len(self.history)):
                m = self.history[i]
                if m.get_type() == kind and cond(m):
                    self.cursor = i + 1
                    return m
            if time.monotonic() > deadline:
                raise AssertionError(f"no {kind} within {timeout} s")
            self._pump(0.2)

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        mark = len(self.history)
        self.c.mav.command_long_send(1, 1, cmd, 0, *p)
        self.cursor = mark
        ack = self.wait("COMMAND_ACK", cond=lambda m: m.command == cmd)
        self.cursor = mark  # later waits still see what came with the ACK
        return ack.result

    def set_mode(self, number):
        return self.command(
            mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number
        )

    def latest(self, kind, wait_s=0.3):
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            self._pump(0.05)
        self.cursor = len(self.history)
        for m in reversed(self.history):
            if m.get_type() == kind:
                return m
        return self.wait(kind)


def test_heartbeat_identifies_an_arducopter(sitl):
    _, udp, _ = sitl
    client = Client(f"udpout:127.0.0.1:{udp}")
    hb = client.wait("HEARTBEAT")
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == 0 and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert client.c.mavlink20()


def test_fly_a_sidestep_over_udp(sitl):
    runner, udp, _ = sitl
    client = Client(f"udpout:127.0.0.1:{udp}")
    client.wait("HEARTBEAT")
    assert client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_FAILED
    client.wait("STATUSTEXT", cond=lambda m: "PreArm" in m.text)
    assert client.set_mode(4) == mavlink.MAV_RESULT_ACCEPTED
    client.wait("HEARTBEAT", cond=lambda m: m.custom_mode == 4)
    client.wait("LOCAL_POSITION_NED", timeout=5)  # position estimate: ready
    assert client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    client.wait("HEARTBEAT", cond=lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    assert client.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0) == 0
    client.wait("STATUSTEXT", timeout=6, cond=lambda m: "Takeoff complete" in m.text)
    yaw0 = client.latest("ATTITUDE").yaw
    for _ in range(12):  # 1 m/s right at 10 Hz (wall) = 4 Hz simulated... plenty
        client.c.mav.set_position_target_local_ned_send(
            0,
            1,
            1,
            mavlink.MAV_FRAME_BODY_OFFSET_NED,
            0x05C7,
            0,
            0,
            0,
            0.0,
            1.0,
            0.0,
            0,
            0,
            0,
            0,
            0,
        )
        time.sleep(0.1)
    pos = client.latest("LOCAL_POSITION_NED")
    assert pos.vy == pytest.approx(1.0, abs=0.15) and abs(pos.vx) < 0.15
    assert abs(client.latest("ATTITUDE").yaw - yaw0) < 0.02
    # no more setpoints: GUID_TIMEOUT (3 s simulated) stops the vehicle
    time.sleep(1.5)
    assert abs(client.latest("LOCAL_POSITION_NED").vy) < 0.15
    assert runner.autopilot.counters["guided_timeout"] >= 1
    assert client.command(mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 1) == mavlink.MAV_RESULT_UNSUPPORTED
    assert client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink.MAV_RESULT_DENIED
    assert client.command(mavlink.MAV_CMD_NAV_LAND) == 0


def test_message_interval_and_autopilot_version_over_tcp(sitl):
    _, _, tcp = sitl
    client = Client(f"tcp:127.0.0.1:{tcp}")
    client.wait("HEARTBEAT")
    assert (
        client.command(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 50_000
        )
        == 0
    )
    client.latest("ATTITUDE")
    start = len(client.history)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 1.0:
        client._pump(0.2)
    n = sum(m.get_type() == "ATTITUDE" for m in client.history[start:])
    assert n > 40, "20 Hz simulated at 4x speed is ~80 per wall second"
    assert (
        client.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        == 0
    )
    ver = client.wait("AUTOPILOT_VERSION")
    assert ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    client.c.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_POSITION, 2, 1)
    client.wait("GLOBAL_POSITION_INT")


def test_garbage_and_malformed_input_do_not_stop_it(sitl):
    runner, udp, _ = sitl
    client = Client(f"udpout:127.0.0.1:{udp}")
    client.wait("HEARTBEAT")
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    good = mavlink.MAVLink(None, 255, 190)
    valid = good.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(good)
    broken = bytearray(valid)
    broken[-1] ^= 0xFF  # bad CRC
    for payload in (
        b"\x00" * 64,
        bytes(range(256)),
        b"\xfd" * 40,
        bytes(broken),
        valid[:7],
        b"\xfe\x09" + b"\xff" * 20,
    ):
        raw.sendto(payload, ("127.0.0.1", udp))
    unknown = good.param_request_list_encode(1, 1).pack(good)  # a message it does not serve
    raw.sendto(unknown, ("127.0.0.1", udp))
    raw.close()
    time.sleep(0.3)
    assert client.set_mode(5) == mavlink.MAV_RESULT_ACCEPTED, "still serving"
    c = runner.server.counters
    assert c["bad_data"] + c["decode_error"] >= 3
    assert runner.autopilot.counters["ignored"] >= 1


def test_tlog_is_readable_by_pymavlink(sitl, tmp_path):
    runner, udp, _ = sitl
    client = Client(f"udpout:127.0.0.1:{udp}")
    client.wait("HEARTBEAT")
    client.set_mode(4)
    time.sleep(0.5)
    runner.server.tlog.flush()
    log = mavutil.mavlink_connection(str(tmp_path / "sitl.tlog"))
    kinds = set()
    while (m := log.recv_match()) is not None:
        kinds.add(m.get_type())
    assert {"HEARTBEAT", "ATTITUDE", "COMMAND_LONG", "COMMAND_ACK"} <= kinds
