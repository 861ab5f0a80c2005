"""PX4: the simulated PX4 personality's rules, and the companion against it over real UDP
as PX4 SITL is flown (the SITL sends to the companion's udpin port and to a GCS)."""

import dataclasses
import math
import socket
import threading
import time

import pytest

from beesight.companion.link import MavlinkLink
from beesight.companion.mavlink import mavlink, mavutil
from beesight.companion.mission import Mission
from beesight.companion.settings import LinkConfig
from beesight.companion.transport import memory_pipe
from beesight.control.types import VelocitySetpoint
from beesight.sitl.autopilot.px4 import LOITER, OFFBOARD, POSCTL, SimPx4Autopilot, mode_name
from beesight.sitl.flights.lockstep import build_rig
from beesight.sitl.flights.ports import free_port
from beesight.sitl.flights.sim import configure
from beesight.sitl.vehicle.simulated import SimVehicle
from beesight.sitl.world.files import load_world
from tests.process_helpers import beesight, pipe_bytes, read_tlog, wait_for_line

SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"
GCS = mavlink.MAVLink(None, 255, 190)


# ----------------------------------------------------------------------------- the personality
class Px4InProcess:
    def __init__(self):
        self.vehicle = SimVehicle()
        self.ap = SimPx4Autopilot(self.vehicle, ready_after_s=0.5)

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
        self.ap.handle(GCS.command_long_encode(1, 1, cmd, 0, *p))
        acks = [m for m in self.ap.outbox if m.get_type() == "COMMAND_ACK"]
        self.ap.outbox.clear()
        return acks[-1].result

    def setpoint(self, vx=0.0, vy=0.0, vz=0.0, frame=mavlink.MAV_FRAME_BODY_NED):
        self.ap.handle(
            GCS.set_position_target_local_ned_encode(
                0, 1, 1, frame, 0x05C7, 0, 0, 0, vx, vy, vz, 0, 0, 0, 0, 0
            )
        )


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
    assert flight.runner.autopilot.mode == OFFBOARD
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


# ----------------------------------------------------------------------------- over real UDP
class Px4Sitl:
    """``beesight sitl --autopilot px4``: it sends to the companion's port and to ours (the
    GCS, the test's pilot), as PX4 SITL sends to 14540 and 14550."""

    def __init__(self, tmp, world="straight_corridor"):
        self.companion_port = free_port()
        self.gcs_port = free_port()
        self.camera_port = free_port(socket.SOCK_STREAM)
        self.out = tmp / "sitl"
        self.gcs = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{self.gcs_port}", source_system=255, source_component=190
        )
        self.proc = beesight(
            "sitl",
            "--autopilot",
            "px4",
            "--world",
            world,
            "--udp",
            f"udpout:127.0.0.1:{self.companion_port}",
            "--tcp",
            "",
            "--udpout",
            f"udpout:127.0.0.1:{self.gcs_port}",
            "--camera-port",
            str(self.camera_port),
            "--out",
            str(self.out),
        )
        line = self.proc.stdout.readline()
        assert "beesight sitl: px4" in line, line
        self.history = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._pump, daemon=True)
        self._thread.start()

    def _pump(self):
        while not self._stop.is_set():
            m = self.gcs.recv_match(blocking=True, timeout=0.1)
            if m is not None and m.get_type() != "BAD_DATA":
                self.history.append((time.time(), m))  # the clock of the companion's .tlog

    @property
    def camera_url(self):
        return f"http://127.0.0.1:{self.camera_port}/stream.mjpg"

    def mode(self):
        beats = [m for _, m in self.history if m.get_type() == "HEARTBEAT"]
        return mode_name(beats[-1].custom_mode) if beats else None

    def wait(self, what, cond, timeout_s=30.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if cond():
                return
            time.sleep(0.05)
        raise AssertionError(f"{what}: not within {timeout_s} s; mode {self.mode()}")

    def command(self, cmd, *p):
        p = list(p) + [0.0] * (7 - len(p))
        n = len(self.history)
        self.gcs.mav.command_long_send(1, 1, cmd, 0, *p)
        self.wait(
            f"ack {cmd}",
            lambda: any(
                m.get_type() == "COMMAND_ACK" and m.command == cmd for _, m in self.history[n:]
            ),
            5.0,
        )
        return next(
            m.result
            for _, m in self.history[n:]
            if m.get_type() == "COMMAND_ACK" and m.command == cmd
        )

    def texts(self):
        return [m.text for _, m in self.history if m.get_type() == "STATUSTEXT"]

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=2)
        if self.proc.poll() is None:
            self.proc.send_signal(2)
            self.proc.wait(timeout=20)
        self.gcs.close()
        import json

        return json.loads((self.out / "sitl_summary.json").read_text())


def _fly(sitl, tmp, *extra, camera=None, config=None):
    log_dir = tmp / "fly"
    args = ["fly", "--connect", f"udpin:127.0.0.1:{sitl.companion_port}"]
    args += ["--camera", camera or sitl.camera_url, "--log-dir", str(log_dir), *extra]
    if config:
        args += ["--config", str(config)]
    return beesight(*args), log_dir


def _sent(log_dir, kind=SETPOINT):
    return [
        (t, m)
        for t, m in read_tlog(log_dir / "companion.tlog")
        if m.get_type() == kind and m.get_srcComponent() == 191
    ]


def test_px4_pilot_switches_to_offboard_after_the_companion_started_then_to_posctl(tmp_path):
    sitl = Px4Sitl(tmp_path)
    proc, log_dir = _fly(sitl, tmp_path, "--duration", "30")
    try:
        wait_for_line(proc, "beesight fly: autopilot px4", timeout_s=30)
        sitl.wait(
            "position", lambda: any(m.get_type() == "LOCAL_POSITION_NED" for _, m in sitl.history)
        )
        assert sitl.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert sitl.command(mavlink.MAV_CMD_NAV_TAKEOFF) == 0
        sitl.wait("AUTO.LOITER after the take-off", lambda: sitl.mode() == "LOITER", 20)
        # the pilot asks for OFFBOARD: the companion has streamed since it started. A real-time
        # SITL that fell behind the wall clock catches up in a burst that can look like a
        # gap in the stream to its PX4 rules; a pilot refused would ask again, and so do we
        for _attempt in range(4):
            result = sitl.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)
            if result == 0:
                break
            time.sleep(1.0)
        assert result == 0, sitl.texts()
        wait_for_line(proc, "engaged", timeout_s=15)
        time.sleep(4.0)
        assert sitl.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 3, 0) == 0  # POSCTL
        switched = time.time()
        time.sleep(3.0)
        proc.send_signal(2)
        out, _ = proc.communicate(timeout=30)
    finally:
        summary = sitl.stop()
    sent = _sent(log_dir)
    moving = [t for t, m in sent if m.vx > 0.05]
    assert moving, "it flew in OFFBOARD"
    assert max(moving) < switched + 1.0 + 0.2, "no command after the pilot took over"
    after = [m for t, m in sent if t > switched + 1.2]
    assert after and all(m.vx == 0 and m.vy == 0 for m in after), "zero velocity streams on"
    assert all(m.coordinate_frame == mavlink.MAV_FRAME_BODY_NED for _, m in sent)
    assert "pilot took over" in (log_dir / "companion.log").read_text()
    assert summary["collisions"] == []


class SlowCamera:
    """A proxy to the SITL camera that answers its first connection ``delay_s`` late."""

    def __init__(self, target_port, delay_s):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(4)
        self.port = self.sock.getsockname()[1]
        self.target, self.delay_s = target_port, delay_s
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                client, _ = self.sock.accept()
            except OSError:
                return
            threading.Thread(target=self._relay, args=(client,), daemon=True).start()

    def _relay(self, client):
        time.sleep(self.delay_s)
        upstream = socket.create_connection(("127.0.0.1", self.target))
        threading.Thread(target=pipe_bytes, args=(upstream, client), daemon=True).start()
        pipe_bytes(client, upstream)

    @property
    def url(self):
        return f"http://127.0.0.1:{self.port}/stream.mjpg"


def test_px4_takeoff_survives_a_slow_compile_and_camera_then_avoids_and_the_end_leaves_offboard(
    tmp_path,
):
    config = tmp_path / "slow.toml"
    config.write_text("[control]\ncompile_max_nodes = 250000\n")  # a compile of ~3-5 s
    sitl = Px4Sitl(tmp_path)
    camera = SlowCamera(sitl.camera_port, 2.0)
    proc, log_dir = _fly(
        sitl, tmp_path, "--takeoff", "1.5", "--duration", "20", camera=camera.url, config=config
    )
    try:
        out, _ = proc.communicate(timeout=120)
        ended = time.time()
        time.sleep(2.5)  # the stream has ended with the companion: PX4 leaves OFFBOARD
    finally:
        summary = sitl.stop()
    assert proc.returncode == 0 and "ended (duration)" in out, out[-3000:]
    texts = [m.text for _, m in sitl.history if m.get_type() == "STATUSTEXT"]
    beats = [(t, mode_name(m.custom_mode)) for t, m in sitl.history if m.get_type() == "HEARTBEAT"]
    offboard = [t for t, mode in beats if mode == "OFFBOARD"]
    assert offboard, beats[-5:]
    while_flying = [mode for t, mode in beats if offboard[0] <= t <= offboard[-1]]
    assert set(while_flying) == {"OFFBOARD"}, "OFFBOARD held through compile and camera"
    assert summary["collisions"] == [], summary
    assert summary["final_position_ned_m"][0] > 8.0, "avoided along the corridor"
    log = (log_dir / "companion.log").read_text()
    assert "engaged" in log
    # the stream ended with the companion: OFFBOARD lost after COM_OF_LOSS_T (1 s), seen at
    # the next 1 Hz heartbeat
    last_setpoint = max(t for t, _ in _sent(log_dir))
    assert last_setpoint <= ended
    exit_t = min(t for t, mode in beats if t > offboard[-1] and mode != "OFFBOARD")
    assert 1.0 <= exit_t - last_setpoint <= 2.3, exit_t - last_setpoint
    assert "Failsafe activated" in texts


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
    from beesight.companion.stream import SetpointStream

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
