"""Real ArduPilot firmware in the loop: the harness as the world, camera and physics of an
ArduCopter SITL over its JSON interface. The interface's timing (lockstep, repeats, restarts,
frame-rate changes) against packets as SIM_JSON.cpp sends them; the whole flight (harness,
firmware, companion as processes) against the stand-in firmware, which speaks the real wire
protocols; and, when BEESIGHT_ARDUCOPTER names a real ArduCopter SITL build, against it."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from beesight.sitl.firmware.ardupilot_json import encode_servo_packet, hover_pwm
from beesight.sitl.firmware.harness import FirmwareHarness
from beesight.sitl.firmware.launch import arducopter_command, free_instance
from beesight.sitl.flights.sim import configure
from beesight.sitl.vehicle.dynamics import QuadDynamics
from beesight.sitl.world.files import load_world

STANDIN = Path(__file__).resolve().parents[1] / "standin_arducopter.py"


class Firmware:
    """Plays SIM_JSON.cpp's side by hand: a servo packet per frame, each answer awaited."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(2.0)
        self.addr = ("127.0.0.1", port)

    def frame(self, count: int, pwm: int, rate: int = 1200) -> dict:
        self.sock.sendto(encode_servo_packet(rate, count, [pwm] * 4), self.addr)
        return json.loads(self.sock.recvfrom(65536)[0])


@pytest.fixture
def harness(tmp_path):
    cfg = configure(None, "straight_corridor", None, None, 0, None, True)
    h = FirmwareHarness(load_world("straight_corridor"), cfg, tmp_path, json_port=0, camera_port=0)
    stop = threading.Event()
    t = threading.Thread(target=h.serve, args=(None, stop.is_set))
    t.start()
    yield h
    stop.set()
    t.join()
    h.close()


def test_time_is_the_firmwares_the_camera_follows_it_and_a_rate_change_keeps_the_state(harness):
    fw = Firmware(harness.server.port)
    climb = hover_pwm(QuadDynamics()) + 150
    for count in range(1, 1201):  # one second at 1200 Hz
        state = fw.frame(count, climb)
    assert harness.time_s == pytest.approx(1.0, abs=1e-6)
    time.sleep(0.3)
    assert harness.time_s == pytest.approx(1.0, abs=1e-6), "no packet, no time (lockstep)"
    assert harness.frames_published == 11, "t = 0, 0.1, ..., 1.0 s: 10 fps of firmware time"
    assert fw.frame(1200, climb) == state, "a repeated frame is answered, not stepped"
    height = -state["position"][2]
    assert height > 0.3
    for count in range(1201, 1601):  # SIM_RATE_HZ to 400: the vehicle flies on
        state = fw.frame(count, climb, rate=400)
    assert harness.server.rate_changes == 1
    assert harness.time_s == pytest.approx(2.0, abs=1e-6)
    assert -state["position"][2] > height, "kept climbing: not reset by the new rate"
    assert harness.server.restarts == 0


def test_a_firmware_restart_resets_the_vehicle_and_the_harness_clock_goes_on(harness):
    fw = Firmware(harness.server.port)
    climb = hover_pwm(QuadDynamics()) + 150
    for count in range(1, 1201):
        fw.frame(count, climb)
    state = fw.frame(0, 1000)  # SITL started again: frame_count from 0
    assert harness.server.restarts == 1
    assert state["timestamp"] == pytest.approx(1 / 1200), "the physics starts again"
    assert -state["position"][2] < 0.1, "back on the ground at the start"
    assert harness.time_s == pytest.approx(1.0 + 1 / 1200, abs=1e-6), "the journal's time goes on"
    events = (Path(harness.journal.folder) / "events.jsonl").read_text()
    assert "firmware_restart" in events


def test_the_firmware_is_started_with_its_own_arguments(tmp_path):
    cmd = arducopter_command(Path("/x/arducopter"), 3, "1,2,3,4", [tmp_path / "a.parm"], 2.0)
    assert cmd[:5] == ["/x/arducopter", "--model", "JSON:127.0.0.1", "-I", "3"]
    assert cmd[cmd.index("--speedup") + 1] == "2" and cmd[cmd.index("--serial0") + 1] == "tcp:0"
    assert cmd[-1].endswith("a.parm") and cmd[cmd.index("--home") + 1] == "1,2,3,4"
    assert free_instance() >= 0


def _sim_firmware(
    tmp_path: Path, binary: str, world: str, duration_s: float, firmware: str = "ardupilot"
) -> dict:
    out = tmp_path / world
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "beesight.companion.cli",
            "sim",
            "--firmware",
            firmware,
            "--binary",
            binary,
            "--world",
            world,
            "--duration",
            str(duration_s),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=duration_s + 300,
    )
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert (out / "report.html").is_file() and (out / "sitl.json").is_file()
    assert (out / "fly" / "frames.csv").is_file() and (out / "sitl" / "trajectory.csv").is_file()
    # the simulated physics' own counters (the harness's summary)
    summary = json.loads((out / "sitl" / "sitl_summary.json").read_text())
    return metrics | {"physics": summary["autopilot"]}


def test_the_stand_in_firmware_flies_a_whole_avoidance_flight_through_the_camera(tmp_path):
    """``beesight sim --firmware ardupilot --binary tests/standin_arducopter.py``: harness,
    firmware and companion as processes; the firmware's motors fly the harness's physics,
    the companion sees the harness's camera and commands the firmware over TCP MAVLink."""
    m = _sim_firmware(tmp_path, str(STANDIN), "straight_corridor", 15.0)
    assert not m["collided"], m["collisions"]
    assert m["landed"], "landed at the end"
    assert m["companion_exit_reason"] == "duration"
    assert m["max_speed_m_s"] > 0.5, "it flew forward through the camera's flow"
    assert m["physics"]["json_frames"] > 15 * 1200 * 0.9, "every physics step a servo packet"
    assert m["latency_ms_median"] is not None and m["latency_ms_median"] < 200
    assert 0.5 < m["real_time_factor"] <= 1.2, "real time: the firmware's clock"
    frames = (tmp_path / "straight_corridor" / "fly" / "frames.csv").read_text().splitlines()
    # 15 s of avoidance at 10 fps; a loaded machine's real-time companion drops some (95 seen)
    assert len(frames) > 50, "the companion flew on the camera's frames"


@pytest.mark.parametrize("world", ["straight_corridor", "pillars"])
def test_a_real_arducopter_sitl_avoids_through_the_camera(tmp_path, world):
    """With a real ArduCopter SITL build (BEESIGHT_ARDUCOPTER=/path/to/arducopter): take-off,
    20 s of avoidance through the harness's camera, no collision, landed, the run folder."""
    binary = os.environ.get("BEESIGHT_ARDUCOPTER")
    if not binary:
        pytest.skip(
            "did not run: set BEESIGHT_ARDUCOPTER=/path/to/arducopter (ArduPilot's ./waf copter"
            " build for the sitl board) to fly the real firmware in the loop"
        )
    m = _sim_firmware(tmp_path, binary, world, 20.0)
    assert not m["collided"], m["collisions"]
    assert m["landed"]
    assert m["max_speed_m_s"] > 0.3
