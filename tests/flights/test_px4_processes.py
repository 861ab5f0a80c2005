"""PX4 as processes: the companion against the simulated PX4 over real UDP as PX4 SITL is
flown (the SITL sends to the companion's udpin port and to a GCS)."""

import socket
import threading
import time

from beesight.companion.mavlink.dialect import mavlink, mavutil
from beesight.sitl.autopilot.px4 import mode_name
from beesight.sitl.flights.ports import free_port
from tests.process_helpers import beesight, pipe_bytes, read_tlog, wait_for_line

SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"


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
    assert after == [], "nothing at all once the pilot took over (not even zero velocity)"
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
    # the end is the stop path: zero velocity for stop_hold_s, then Hold (AUTO.LOITER) asked
    # for and acknowledged, never PX4's own offboard-loss failsafe
    last_setpoint = max(t for t, _ in _sent(log_dir))
    assert last_setpoint <= ended
    exit_t, exit_mode = min(
        (t, mode) for t, mode in beats if t > offboard[-1] and mode != "OFFBOARD"
    )
    assert exit_mode == "LOITER", beats[-5:]
    assert exit_t - last_setpoint <= 1.5, exit_t - last_setpoint
    assert "Failsafe activated" not in texts
    assert "handed over to LOITER" in log
