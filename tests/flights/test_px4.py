"""PX4: the simulated PX4 personality's rules, in process (the processes over UDP:
test_px4_processes.py)."""

import dataclasses
import math

import pytest

from beesight.companion.mavlink.dialect import mavlink, velocity_target
from beesight.companion.mavlink.link import MavlinkLink
from beesight.companion.mavlink.transport import memory_pipe
from beesight.companion.mission import Mission
from beesight.companion.settings import LinkConfig
from beesight.control.types import VelocitySetpoint
from beesight.sitl.autopilot.px4 import LOITER, OFFBOARD, POSCTL, SimPx4Autopilot, mode_name
from beesight.sitl.flights.lockstep import build_rig
from beesight.sitl.flights.sim import configure
from beesight.sitl.vehicle.simulated import SimVehicle
from beesight.sitl.world.files import load_world

SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"


# ----------------------------------------------------------------------------- the personality
class Px4InProcess:
    def __init__(self):
        self.vehicle = SimVehicle()
        self.ap = SimPx4Autopilot(self.vehicle, ready_after_s=0.5)
        self.gcs = mavlink.MAVLink(None, 255, 190)  # the test's ground station

    def run(self, seconds, every=None):
        for _ in range(int(round(seconds / 0.01))):
            if every is not None:
                every()
            self.vehicle.advance(self.vehicle.time_s + 0.01)
            self.ap.tick()
        out, self.ap.outbox = self.ap.outbox, []
        return out

    def command(self, cmd, *p):
        p = list(p) + [0.0] * (7 - len(p))
        self.ap.handle(self.gcs.command_long_encode(1, 1, cmd, 0, *p))
        acks = [m for m in self.ap.outbox if m.get_type() == "COMMAND_ACK"]
        self.ap.outbox.clear()
        return acks[-1].result

    def setpoint(self, vx=0.0, vy=0.0, vz=0.0, frame=mavlink.MAV_FRAME_BODY_NED):
        sp = VelocitySetpoint(vx, vy, vz, 0.0, 0.0)
        self.ap.handle(velocity_target(self.gcs, sp, frame=frame))


def test_px4_heartbeat_and_custom_mode_encoding():
    sim = Px4InProcess()
    hb = sim.ap.heartbeat()
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4 and hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert hb.custom_mode == (4 << 16) | (3 << 24) and mode_name(hb.custom_mode) == "LOITER"
    assert mode_name(OFFBOARD) == "OFFBOARD" and OFFBOARD == 6 << 16


def test_px4_offboard_needs_a_stream_of_more_than_a_second_and_leaves_after_the_timeout():
    sim = Px4InProcess()
    sim.run(1.0)
    set_offboard = (mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    assert sim.command(*set_offboard) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    sim.run(0.5, every=sim.setpoint)  # 0.5 s of stream: not yet
    assert sim.command(*set_offboard) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    sim.run(0.7, every=sim.setpoint)
    assert sim.command(*set_offboard) == mavlink.MAV_RESULT_ACCEPTED
    assert sim.ap.mode == OFFBOARD
    assert sim.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    sim.run(3.0, every=lambda: sim.setpoint(vz=-1.0))
    assert sim.vehicle.state.height_m > 1.5, "an OFFBOARD climb takes it off"
    out = sim.run(0.95)
    assert sim.ap.mode == OFFBOARD, "within COM_OF_LOSS_T"
    out = sim.run(0.2)
    assert sim.ap.mode == POSCTL, "offboard lost: COM_OBL_RC_ACT's default, POSCTL"
    assert any(m.get_type() == "STATUSTEXT" and "Failsafe" in m.text for m in out)


def test_px4_takeoff_command_leaves_for_auto_takeoff_then_loiter_and_preflight_disarm():
    sim = Px4InProcess()
    sim.run(1.0)
    assert sim.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert sim.command(mavlink.MAV_CMD_NAV_TAKEOFF) == mavlink.MAV_RESULT_ACCEPTED
    assert mode_name(sim.ap.mode) == "TAKEOFF"
    sim.run(8.0)
    assert sim.ap.mode == LOITER and sim.vehicle.state.height_m > 2.2
    idle = Px4InProcess()
    idle.run(1.0)
    idle.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    out = idle.run(10.5)
    assert not idle.ap.armed, "COM_DISARM_PRFLT"
    assert any("preflight" in m.text for m in out if m.get_type() == "STATUSTEXT")


def test_px4_rejects_frames_it_does_not_support():
    sim = Px4InProcess()
    sim.run(1.0)
    sim.run(1.2, every=sim.setpoint)
    sim.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    sim.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    sim.setpoint(frame=mavlink.MAV_FRAME_BODY_OFFSET_NED)
    assert sim.ap.counters["setpoint_bad_frame"] == 1


# ----------------------------------------------------------------------------- the companion
def test_each_autopilot_gets_the_body_frame_it_rotates_by_yaw_only():
    for kind, frame in (
        (mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_FRAME_BODY_NED),
        (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_FRAME_BODY_OFFSET_NED),
    ):
        a, b = memory_pipe(lambda t, ready: None)
        link = MavlinkLink(a, LinkConfig())
        ap = mavlink.MAVLink(None, 1, 1)
        b.write(ap.heartbeat_encode(2, kind, 0x81, 0, 4).pack(ap))
        link.poll()
        link.send_velocity(VelocitySetpoint(1.0, 0.5, 0.0, 0.0, 0.0))
        parser = mavlink.MAVLink(None, 0, 0)
        (msg,) = parser.parse_buffer(b.read())
        assert msg.coordinate_frame == frame and msg.type_mask == 0x05C7
        assert (msg.vx, msg.vy, msg.yaw_rate) == (1.0, 0.5, 0.0)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_forward_is_the_vehicles_heading_not_north(autopilot):
    """At a heading of 120 degrees a forward command must fly along 120 degrees: a body-frame
    command sent in a local frame would fly north and pass a heading-0 test."""
    cfg = configure(None, "pillars", None, None, 0, autopilot)
    world = load_world("pillars")
    world = dataclasses.replace(world, start=dataclasses.replace(world.start, yaw_deg=120.0))
    rig = build_rig(cfg, world)
    mission = Mission(rig.link, rig.camera, cfg, print_status=False, write_logs=False)
    mission.wait_ready()
    mission.set_mode("OFFBOARD" if mission.is_px4 else "GUIDED")
    mission.arm()
    mission.takeoff(1.5)
    n0, e0, _ = rig.runner.vehicle.state.position_ned_m
    for _ in range(30):  # 1 m/s forward for 3 s, refreshed as the avoidance loop does
        mission.link.poll()  # and reading the autopilot as it does (a vehicle not heard from
        # for 1.85 s is not commanded)
        mission.stream.set(VelocitySetpoint(1.0, 0.0, 0.0, 0.0, 0.0), send_now=True)
        rig.clock.sleep(0.1)
    n1, e1, _ = rig.runner.vehicle.state.position_ned_m
    course = math.degrees(math.atan2(e1 - e0, n1 - n0)) % 360
    assert math.hypot(n1 - n0, e1 - e0) > 2.0 and abs(course - 120.0) < 5.0, course
    assert abs(math.degrees(rig.runner.vehicle.state.yaw_rad) % 360 - 120.0) < 3.0
    mission.close()
    rig.runner.close()


def test_px4_lockstep_flight_reaches_the_goal_in_offboard():
    from beesight.sitl.flights.flight import LockstepFlight

    cfg = configure(None, "straight_corridor", None, None, 0, "px4")
    flight = LockstepFlight(cfg, load_world("straight_corridor"), 40.0)
    r = flight.run()
    assert r.metrics.goal_reached and not r.metrics.collided, r.metrics
    # flown in OFFBOARD to the end, then the stop path handed over to Hold (AUTO.LOITER)
    assert r.companion["failsafe_frames"].get("engaged", 0) == len(r.frames)
    assert flight.runner.autopilot.mode_label == "LOITER"
    assert flight.runner.autopilot.counters["offboard_loss"] == 0


def test_a_camera_lost_action_the_autopilot_lacks_is_refused_at_load(tmp_path):
    from beesight.companion.config import load_config
    from beesight.config.errors import ConfigError

    bad = tmp_path / "bad.toml"
    bad.write_text('[companion.failsafe]\ncamera_lost_action_px4 = "BRAKE"\n')
    with pytest.raises(ConfigError) as err:
        load_config(bad)
    text = str(err.value)
    assert "bad.toml" in text and "camera_lost_action_px4" in text and "HOLD" in text


class _ManualClock:
    """A clock whose time and timer the test moves by hand."""

    def __init__(self):
        self.t, self.fn = 0.0, None

    def now(self):
        return self.t

    def every(self, period_s, fn):
        self.fn = fn
        return self

    def cancel(self):
        self.fn = None

    def unix_s(self):
        return self.t


def _stream_for(autopilot: int, armed: bool, mode: int):
    from beesight.companion.loop.stream import SetpointStream

    clock = _ManualClock()
    a, b = memory_pipe(lambda t, ready: None)
    link = MavlinkLink(a, LinkConfig(), clock)
    ap = mavlink.MAVLink(None, 1, 1)
    b.write(ap.heartbeat_encode(2, autopilot, 0x81 | (0x80 if armed else 0), mode, 4).pack(ap))
    link.poll()
    stream = SetpointStream(link, 10.0, clock)
    stream.start()
    parser = mavlink.MAVLink(None, 0, 0)

    def tick(seconds):
        sent = []
        for _ in range(int(round(seconds / 0.1))):
            clock.t += 0.1
            clock.fn()
            sent += parser.parse_buffer(b.read()) or []
        return sent

    return stream, tick


def test_the_stream_fills_gaps_with_what_not_commanding_sends():
    go = VelocitySetpoint(1.0, 0.0, 0.0, 0.0, 0.0)
    # PX4 in OFFBOARD, armed: zero velocity when idle; a fresh command; stale -> zero again
    stream, tick = _stream_for(mavlink.MAV_AUTOPILOT_PX4, True, OFFBOARD)
    assert [m.vx for m in tick(0.5)] == [0.0] * 5, "proof of life while not commanding"
    stream.set(go)
    assert [m.vx for m in tick(0.1)] == [1.0], "a fresh command is repeated"
    assert [m.vx for m in tick(0.4)][-2:] == [0.0, 0.0], "a command nobody refreshes expires"
    # PX4 outside OFFBOARD: only zeros, whatever the command
    stream, tick = _stream_for(mavlink.MAV_AUTOPILOT_PX4, True, POSCTL)
    stream.set(go)
    assert all(m.vx == 0.0 for m in tick(0.5))
    # ArduPilot not in GUIDED: silence, as before
    stream, tick = _stream_for(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, True, 5)
    stream.set(go)
    assert tick(0.5) == []
