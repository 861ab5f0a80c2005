"""Real PX4 firmware in the loop: the harness as the simulator of a PX4 SITL over PX4's
simulator_mavlink HIL messages (TCP 4560). The interface (message fields, rates, the lockstep
on the sensor times, restarts) against PX4's side played by hand; the whole flight against the
stand-in PX4, which speaks the real wire protocols; and, when BEESIGHT_PX4 names a real PX4
SITL build's bin/px4, against it."""

from __future__ import annotations

import math
import os
import threading
from pathlib import Path

import numpy as np
import pytest

from beesight.companion.mavlink.dialect import mavlink
from beesight.sitl.firmware.hil_client import HilPhysicsClient
from beesight.sitl.firmware.launch import free_px4_instance, px4_command
from beesight.sitl.firmware.px4_hil import MAG_NED_GAUSS, Px4HilServer, pressure_hpa
from beesight.sitl.vehicle.dynamics import QuadDynamics
from tests.flights.test_firmware_ardupilot import _sim_firmware

STANDIN = Path(__file__).resolve().parents[1] / "standin_px4.py"


@pytest.fixture
def server():
    restarts = []
    srv = Px4HilServer(
        lambda: QuadDynamics(rate_hz=1000), port=0, on_restart=lambda: restarts.append(1)
    )
    srv.speedup = 50.0  # the test's own pace (PX4_SIM_SPEED_FACTOR)
    stop = threading.Event()
    t = threading.Thread(target=srv.serve, args=(stop.is_set,))
    t.start()
    yield srv
    stop.set()
    t.join()
    srv.close()


def test_px4_drives_the_lockstep_one_actuator_message_per_sensor_step(server):
    px4 = HilPhysicsClient("127.0.0.1", server.port)  # HEARTBEAT, state requested, 1st sensor
    t0 = px4.time_s
    for _ in range(250):  # one second of PX4's time at 250 Hz
        px4.step((0.0, 0.0, 0.0, 0.0))
    assert px4.time_s - t0 == pytest.approx(1.0, abs=1e-6), "4 ms a step: HIL_SENSOR time_usec"
    assert server.actuator_messages == 250
    waits = server.sensor_messages
    threading.Event().wait(0.3)
    assert server.sensor_messages == waits, "no HIL_ACTUATOR_CONTROLS, no next HIL_SENSOR"
    assert server.state_requested, "HIL_STATE_QUATERNION sent once PX4 asked for it"
    s = px4.state()
    assert s.height_m == pytest.approx(0.0, abs=0.1) and s.on_ground
    assert px4._imu.zacc == pytest.approx(-9.81, abs=0.3), "specific force at rest"
    mag = np.array([px4._imu.xmag, px4._imu.ymag, px4._imu.zmag])
    assert np.linalg.norm(mag) == pytest.approx(float(np.linalg.norm(MAG_NED_GAUSS)), abs=0.02)
    assert px4._imu.abs_pressure == pytest.approx(pressure_hpa(584.0), abs=0.1)
    px4.close()


def test_armed_motors_fly_the_harness_physics_and_a_reconnect_restarts(server):
    px4 = HilPhysicsClient("127.0.0.1", server.port, armed=lambda: True)
    for _ in range(250):
        px4.step((0.7, 0.7, 0.7, 0.7))  # more than hover (0.49): climb
    assert server.armed
    assert px4.state().height_m > 0.5, "the motors lifted the harness's vehicle"
    px4.close()
    again = HilPhysicsClient("127.0.0.1", server.port)  # PX4 restarted
    assert server.restarts == 1
    assert again.state().height_m == pytest.approx(0.0, abs=0.1), "a fresh vehicle at the start"
    again.close()


def test_gps_at_10_hz_with_the_sensor_fields_px4_reads():
    from beesight.sitl.firmware.px4_hil import hil_gps, hil_sensor

    mav = mavlink.MAVLink(None, 1, 51)
    dyn = QuadDynamics(rate_hz=1000)
    s = dyn.state()
    msg = hil_sensor(mav, s, 1000, np.random.default_rng(0))
    assert msg.fields_updated == 0b1101111111111 and msg.id == 0
    gps = hil_gps(mav, s, 1000)
    assert gps.fix_type == 3 and gps.eph == 30 and abs(gps.lat * 1e-7 - s.lat_deg) < 1e-6
    assert math.isclose(gps.alt / 1000, 584.0 + s.height_m, abs_tol=0.01)


def test_px4_is_started_with_its_own_arguments(tmp_path):
    cmd = px4_command(Path("/b/px4_sitl_default/bin/px4"), 2, tmp_path)
    assert cmd[:3] == ["/b/px4_sitl_default/bin/px4", "-i", "2"]
    assert cmd[-1] == "/b/px4_sitl_default/etc" and "etc/init.d-posix/rcS" in cmd
    assert free_px4_instance() >= 0


def test_the_stand_in_px4_flies_a_whole_avoidance_flight_through_the_camera(tmp_path):
    """``beesight sim --firmware px4 --binary tests/standin_px4.py``: harness (simulator on
    TCP 4560 + N), PX4 stand-in and companion (OFFBOARD over UDP 14540 + N) as processes."""
    m = _sim_firmware(tmp_path, str(STANDIN), "straight_corridor", 15.0, "px4")
    assert not m["collided"], m["collision_with"]
    assert m["landed"] and m["companion_exit_reason"] == "duration"
    assert m["max_speed_m_s"] > 0.5
    hil = m["physics"]
    assert hil["hil_sensor"] - hil["hil_actuator_controls"] <= 2, "lockstep: one each"
    assert 0.5 < m["real_time_factor"] <= 1.2


@pytest.mark.parametrize("world", ["straight_corridor", "pillars"])
def test_a_real_px4_sitl_avoids_through_the_camera(tmp_path, world):
    """With a real PX4 SITL build (BEESIGHT_PX4=/path/to/build/px4_sitl_default/bin/px4):
    take-off in OFFBOARD, 20 s of avoidance through the camera, no collision, landed."""
    binary = os.environ.get("BEESIGHT_PX4")
    if not binary:
        pytest.skip(
            "did not run: set BEESIGHT_PX4=/path/to/build/px4_sitl_default/bin/px4 (PX4's make"
            " px4_sitl_default) to fly the real firmware in the loop"
        )
    m = _sim_firmware(tmp_path, binary, world, 20.0, "px4")
    assert not m["collided"], m["collision_with"]
    assert m["landed"]
    assert m["max_speed_m_s"] > 0.3
