"""The simulated vehicle flown through the simulated autopilot, in-process."""

import math

import numpy as np
import pytest

from beesight.companion.mavlink.dialect import mavlink
from beesight.sitl.vehicle.flight_controller import FlightTarget
from beesight.sitl.vehicle.simulated import SimVehicle, Wind
from tests.sitl_helpers import POS_ONLY, VEL_ONLY, InProcessSitl


@pytest.fixture
def sim():
    s = InProcessSitl()
    s.takeoff_to(2.0)
    return s


def test_hover_holds_altitude_within_10_cm_for_10_s(sim):
    heights = []
    sim.run(10.0, every=lambda s: heights.append(s.state.height_m))
    home = -sim.ap.home_ned_m[2]
    assert max(abs(h - home - 2.0) for h in heights) < 0.1


def test_body_frame_velocity_steps_are_tracked(sim):
    yaw0 = sim.state.yaw_rad
    sim.stream(1.0, 0.0, 2.0)
    vn, ve, _ = sim.state.velocity_ned_m_s
    assert vn == pytest.approx(1.0, rel=0.1) and abs(ve) < 0.1
    sim.stream(0.0, 1.0, 2.0)
    vn, ve, _ = sim.state.velocity_ned_m_s
    assert ve == pytest.approx(1.0, rel=0.1) and abs(vn) < 0.1
    assert abs(sim.state.yaw_rad - yaw0) < math.radians(1.0), "heading held while sidestepping"


def test_lateral_step_response():
    """1 m/s sidestep from hover: within 10% after 1 s and stays there; overshoot < 10%."""
    v = SimVehicle()
    v.target = FlightTarget("position", position_ned_m=(0.0, 0.0, -2.0))
    v.advance(6.0)
    v.target = FlightTarget("velocity", velocity_ned_m_s=(0.0, 1.0, 0.0), yaw_rad=0.0)
    t0 = v.time_s
    ve = []
    while v.time_s < t0 + 3.0:
        v.advance(v.time_s + 0.01)
        ve.append((v.time_s - t0, v.state.velocity_ned_m_s[1]))
    after = [e for t, e in ve if t >= 1.0]
    assert all(abs(e - 1.0) < 0.1 for e in after)
    assert max(e for _, e in ve) < 1.1
    signs = np.sign(np.diff([e for t, e in ve if t >= 0.5]))
    assert (np.diff(signs[signs != 0]) != 0).sum() <= 2, "no oscillation"


def test_velocity_only_mask_turns_to_face_the_direction_of_travel(sim):
    sim.stream(0.0, 1.0, 4.0, frame=mavlink.MAV_FRAME_LOCAL_NED, mask=VEL_ONLY)
    assert sim.state.yaw_rad == pytest.approx(math.pi / 2, abs=math.radians(5))


def test_body_frames_rotate_by_yaw_only():
    sim = InProcessSitl(yaw_deg=90.0)
    sim.takeoff_to(2.0)
    sim.stream(1.0, 0.0, 3.0)  # forward while facing east
    vn, ve, _ = sim.state.velocity_ned_m_s
    assert ve == pytest.approx(1.0, rel=0.1) and abs(vn) < 0.1


def test_velocity_target_times_out_after_3_s_and_the_vehicle_holds(sim):
    sim.stream(0.0, 1.0, 1.0)
    assert sim.state.velocity_ned_m_s[1] > 0.8
    sim.run(2.5)
    assert sim.state.velocity_ned_m_s[1] > 0.8, "still flying before 3 s"
    sim.run(3.0)
    assert abs(sim.state.velocity_ned_m_s[1]) < 0.1
    assert sim.ap.counters["guided_timeout"] == 1


def test_position_target_in_local_ned(sim):
    home = sim.ap.home_ned_m
    sim.ap.handle(
        sim.gcs.set_position_target_local_ned_encode(
            0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, POS_ONLY, 3.0, -2.0, -2.5, 0, 0, 0, 0, 0, 0, 0, 0
        )
    )
    sim.run(8.0)
    n, e, d = sim.state.position_ned_m
    assert (n - home[0], e - home[1], d - home[2]) == pytest.approx((3.0, -2.0, -2.5), abs=0.15)


@pytest.mark.parametrize(
    ("frame", "values", "counter"),
    [
        (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, (0.0, 1.0, 0.0), "setpoint_bad_frame"),
        (mavlink.MAV_FRAME_BODY_OFFSET_NED, (float("nan"), 1.0, 0.0), "setpoint_nan"),
        (mavlink.MAV_FRAME_BODY_OFFSET_NED, (500.0, 0.0, 0.0), "setpoint_absurd"),
    ],
)
def test_bad_setpoints_make_it_stop(sim, frame, values, counter):
    sim.stream(0.0, 1.0, 1.5)
    sim.velocity(*values, frame=frame)
    sim.run(2.0)
    assert abs(sim.state.velocity_ned_m_s[1]) < 0.1 and sim.ap.counters[counter] == 1


def test_setpoints_are_ignored_outside_guided(sim):
    assert sim.set_mode("LOITER") == 0
    sim.stream(0.0, 1.0, 2.0)
    assert abs(sim.state.velocity_ned_m_s[1]) < 0.05
    assert sim.ap.counters["setpoint_not_guided"] >= 10


def test_arming_rules_and_auto_disarm():
    sim = InProcessSitl()
    assert sim.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_FAILED
    sim.run(2.5)
    assert sim.set_mode("LAND") == 0
    assert sim.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_FAILED
    assert sim.set_mode("GUIDED") == 0
    assert (
        sim.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2) == mavlink.MAV_RESULT_FAILED
    ), "takeoff needs arming"
    assert sim.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    sim.run(9.0)
    assert sim.ap.armed
    sim.run(1.5)
    assert not sim.ap.armed, "disarms 10 s after arming without a takeoff"


def test_in_flight_disarm_is_denied_unless_forced(sim):
    assert sim.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink.MAV_RESULT_DENIED
    assert sim.ap.armed


def test_unknown_command_and_mode_results(sim):
    assert sim.command(mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 1) == mavlink.MAV_RESULT_UNSUPPORTED
    assert sim.set_mode("AUTO") == mavlink.MAV_RESULT_FAILED
    assert (
        sim.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 20_000)
        == 0
    )
    assert sim.ap.intervals_s[mavlink.MAVLINK_MSG_ID_ATTITUDE] == pytest.approx(0.02)
    sim.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)


def test_land_descends_and_disarms(sim):
    assert sim.command(mavlink.MAV_CMD_NAV_LAND) == 0
    sim.run(8.0)
    assert not sim.ap.armed and sim.state.on_ground


def test_wind_gusts_are_seeded():
    def flight(seed):
        v = SimVehicle(wind=Wind((1.0, 0.0, 0.0), 0.8, 1.0, np.random.default_rng(seed)))
        v.target = FlightTarget("position", position_ned_m=(0.0, 0.0, -2.0))
        v.advance(5.0)
        return v.state.position_ned_m

    assert flight(1) == flight(1)
    assert flight(1) != flight(2)
