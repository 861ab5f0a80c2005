"""ArduPilot's JSON physics interface: the documented format, over real UDP."""

import json
import socket
import struct
import threading

import pytest

from beesight.sitl.firmware.ardupilot_json import (
    MAGIC_16,
    JsonPhysicsServer,
    ServoPacketError,
    decode_servo_packet,
    encode_servo_packet,
    hover_pwm,
)
from beesight.sitl.vehicle.dynamics import QuadDynamics


def test_servo_packet_layout_is_little_endian_magic_rate_count_pwm16():
    raw = struct.pack("<HHI16H", 18458, 1200, 7, *([1500] * 4 + [0] * 12))
    pkt = decode_servo_packet(raw)
    assert (pkt.frame_rate_hz, pkt.frame_count, pkt.pwm_us[:4]) == (1200, 7, (1500,) * 4)
    assert pkt.motor_commands() == (0.5, 0.5, 0.5, 0.5)
    assert encode_servo_packet(1200, 7, [1500] * 4) == raw
    assert MAGIC_16 == 18458


@pytest.mark.parametrize(
    "raw",
    [
        b"",
        b"\x1a\x48",
        struct.pack("<HHI", 1234, 1200, 1) + b"\0" * 32,
        struct.pack("<HHI16H", 18458, 1200, 1, *[0] * 16)[:-2],
        struct.pack("<HHI16H", 18458, 0, 1, *[0] * 16),
    ],
)
def test_bad_servo_packets_are_refused(raw):
    with pytest.raises(ServoPacketError):
        decode_servo_packet(raw)


class FakeArduPilot:
    """Plays ArduPilot SITL's side: a servo packet per frame, waiting for each reply."""

    def __init__(self, port):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(2.0)
        self.addr = ("127.0.0.1", port)

    def frame(self, count, pwm, rate=1200):
        self.sock.sendto(encode_servo_packet(rate, count, pwm), self.addr)
        data, _ = self.sock.recvfrom(65536)
        return data


@pytest.fixture
def server():
    srv = JsonPhysicsServer(lambda rate: QuadDynamics(rate_hz=rate), port=0)
    stop = threading.Event()
    t = threading.Thread(target=srv.serve, args=(stop.is_set,))
    t.start()
    yield srv
    stop.set()
    t.join()
    srv.close()


def test_replies_are_framed_compact_json_with_specific_force(server):
    ap = FakeArduPilot(server.port)
    data = ap.frame(1, [1000] * 4)
    assert data.startswith(b"\n{") and data.endswith(b"}\n") and data.count(b"\n") == 2
    assert b" " not in data, "compact: no spaces after separators"
    state = json.loads(data)
    assert set(state) >= {"timestamp", "imu", "position", "velocity", "attitude"}
    ax, ay, az = state["imu"]["accel_body"]
    assert abs(ax) < 0.05 and abs(ay) < 0.05 and az == pytest.approx(-9.81, abs=0.05)
    assert state["timestamp"] == pytest.approx(1 / 1200)


def test_frames_step_the_physics_and_repeats_do_not(server):
    ap = FakeArduPilot(server.port)
    pwm = hover_pwm(QuadDynamics()) + 150  # more than hover: climb
    last = None
    for count in range(1, 1201):
        last = json.loads(ap.frame(count, [pwm] * 4))
    assert last["timestamp"] == pytest.approx(1.0, abs=1e-6)
    assert last["position"][2] < -0.3, "climbed"
    assert last["velocity"][2] < -0.2
    again = json.loads(ap.frame(1200, [pwm] * 4))
    assert again == last, "a repeated frame is answered, not stepped"
    restart = json.loads(ap.frame(1, [1000] * 4))
    assert restart["timestamp"] == pytest.approx(1 / 1200), "SITL restarted: vehicle reset"


def test_garbage_is_ignored_and_serving_goes_on(server):
    ap = FakeArduPilot(server.port)
    ap.sock.sendto(b"garbage", ap.addr)
    assert json.loads(ap.frame(1, [1000] * 4))["timestamp"] > 0
    assert server.rejected == 1
