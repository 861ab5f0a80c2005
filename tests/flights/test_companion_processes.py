"""The companion against the simulated autopilot, each in its own process, over real UDP
MAVLink and the SITL camera's MJPEG stream."""

import json
import signal
import threading
import time

import numpy as np
import pytest

from beesight.companion.mavlink.dialect import mavlink, mavutil
from beesight.sitl.render.mjpeg import MjpegServer
from beesight.sitl.render.synthetic import photo_texture, to_bgr
from tests.process_helpers import Sitl, fly, read_tlog, wait_for_line

SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"


def _sent(log_dir, kind):
    return [
        (t, m)
        for t, m in read_tlog(log_dir / "companion.tlog")
        if m.get_type() == kind and m.get_srcComponent() == 191
    ]


def _received(log_dir, kind):
    return [
        (t, m)
        for t, m in read_tlog(log_dir / "companion.tlog")
        if m.get_type() == kind and m.get_srcComponent() == 1
    ]


def test_engages_and_flies_the_corridor_without_collision(tmp_path):
    sitl = Sitl(tmp_path)
    proc, log_dir = fly(sitl, tmp_path, "--takeoff", "1.5", "--duration", "20")
    try:
        out, _ = proc.communicate(timeout=90)
    finally:
        summary = sitl.stop()
    assert proc.returncode == 0, out
    assert "ended (duration)" in out
    assert summary["collisions"] == [], summary
    assert summary["final_position_ned_m"][0] > 8.0, "made progress down the corridor"
    assert abs(summary["final_position_ned_m"][1]) < 1.0, "stayed between the walls"
    fly_summary = json.loads((log_dir / "summary.json").read_text())
    assert fly_summary["frames"] > 150 and fly_summary["bad_frames"] == 0
    assert fly_summary["rss_mb_peak"] > 0, "memory is logged"
    rows = (log_dir / "frames.csv").read_text().splitlines()
    assert len(rows) > 150 and rows[0].startswith("time_s,frame")
    sent = _sent(log_dir, SETPOINT)
    assert all(m.coordinate_frame == mavlink.MAV_FRAME_BODY_OFFSET_NED for _, m in sent)
    assert all(m.type_mask == 0x05C7 and m.yaw_rate == 0.0 for _, m in sent)
    gaps = np.diff([t for t, _ in sent[5:]])
    assert gaps.max() < 0.2, "streamed at a fixed rate, never below 5 Hz"
    beats = _sent(log_dir, "HEARTBEAT")
    assert beats and beats[0][1].type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER


def _pilot(sitl):
    link = mavutil.mavlink_connection(
        f"tcp:127.0.0.1:{sitl.tcp}", source_system=255, source_component=190
    )
    link.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    return link


def test_pilot_mode_change_stops_commands_within_one_period(tmp_path):
    sitl = Sitl(tmp_path)
    proc, log_dir = fly(sitl, tmp_path, "--takeoff", "1.5", "--duration", "12")
    try:
        wait_for_line(proc, "GUIDED   ARMED    engaged", timeout_s=60)
        time.sleep(1.0)
        pilot = _pilot(sitl)
        pilot.mav.command_long_send(
            1,
            1,
            mavlink.MAV_CMD_DO_SET_MODE,
            0,
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            5,
            0,
            0,
            0,
            0,
            0,
        )
        out, _ = proc.communicate(timeout=60)
    finally:
        sitl.stop()
    loiter = [t for t, m in _received(log_dir, "HEARTBEAT") if m.custom_mode == 5]
    assert loiter, "the companion saw LOITER"
    after = [t for t, _ in _sent(log_dir, SETPOINT) if t > loiter[0] + 0.1]
    assert after == [], f"{len(after)} setpoints after the pilot took over"
    texts = [m.text for _, m in _sent(log_dir, "STATUSTEXT")]
    assert any("pilot set LOITER" in t for t in texts), texts
    assert "pilot took over" in (log_dir / "companion.log").read_text()


class FreezableCamera:
    """An MJPEG camera this test controls: moving texture until ``freeze()``."""

    def __init__(self):
        self.server = MjpegServer(port=0)
        self.frozen = threading.Event()
        self.stop = threading.Event()
        self.frozen_at = None
        tex = to_bgr(photo_texture("gravel", (640, 200)))

        def run():
            i = 0
            while not self.stop.is_set():
                if not self.frozen.is_set():
                    self.server.publish(np.ascontiguousarray(tex[:, i % 320 : i % 320 + 320]), i)
                    i += 2
                time.sleep(0.1)

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()

    def freeze(self):
        self.frozen.set()
        self.frozen_at = time.time()

    def close(self):
        self.stop.set()
        self.thread.join()
        self.server.close()


def test_frozen_camera_holds_then_hands_over(tmp_path):
    sitl = Sitl(tmp_path, camera=False)
    cam = FreezableCamera()
    proc, log_dir = fly(
        sitl, tmp_path, "--takeoff", "1.5", "--duration", "15", camera=cam.server.url
    )
    try:
        wait_for_line(proc, "engaged", timeout_s=60)
        time.sleep(1.5)
        cam.freeze()
        out, _ = proc.communicate(timeout=60)
    finally:
        cam.close()
        sitl.stop()
    assert "ended (camera_lost)" in out, out[-2000:]
    frozen = cam.frozen_at
    late = [m for t, m in _sent(log_dir, SETPOINT) if t > frozen + 0.3 + 0.15]
    assert late, "still streaming while holding"
    assert all(m.vx == 0.0 and m.vy == 0.0 for m in late), "zero velocity once stale"
    modes = [
        m
        for t, m in _sent(log_dir, "COMMAND_LONG")
        if m.command == mavlink.MAV_CMD_DO_SET_MODE and t > frozen
    ]
    assert modes and modes[0].param2 == 17, "BRAKE after camera_lost_s"
    log = (log_dir / "companion.log").read_text()
    assert "engaged -> stale_frame" in log and "stale_frame -> camera_lost" in log
    assert "camera lost: BRAKE accepted" in log, "the hand-over confirmed by its ACK"


def test_lost_heartbeat_stops_the_commands(tmp_path):
    sitl = Sitl(tmp_path, camera=False)
    cam = FreezableCamera()  # a camera of its own, which keeps running
    proc, log_dir = fly(
        sitl, tmp_path, "--takeoff", "1.5", "--duration", "14", camera=cam.server.url
    )
    try:
        wait_for_line(proc, "engaged", timeout_s=60)
        time.sleep(1.0)
        sitl.proc.send_signal(signal.SIGSTOP)  # the autopilot falls silent
        stopped = time.time()
        time.sleep(5.0)
        sitl.proc.send_signal(signal.SIGCONT)
        out, _ = proc.communicate(timeout=60)
    finally:
        cam.close()
        sitl.stop()
    beats = [t for t, _ in _received(log_dir, "HEARTBEAT") if t < stopped + 0.5]
    last_beat = max(beats)
    silent = [t for t, _ in _sent(log_dir, SETPOINT) if last_beat + 3.0 + 0.15 < t < stopped + 5]
    assert silent == [], "no setpoints while the link is lost"
    log = (log_dir / "companion.log").read_text()
    assert "engaged -> link_degraded" in log and "link_degraded -> link_lost" in log
    assert "link_lost -> engaged" in log
    late = [m for t, m in _sent(log_dir, SETPOINT) if last_beat + 1.5 + 0.15 < t < stopped + 5]
    assert all(m.vx == 0.0 and m.vy == 0.0 for m in late), "held while heartbeats were late"


def test_sigterm_sends_zero_velocity_before_exit(tmp_path):
    sitl = Sitl(tmp_path)
    proc, log_dir = fly(sitl, tmp_path, "--takeoff", "1.5", "--duration", "60")
    try:
        wait_for_line(proc, "engaged", timeout_s=60)
        time.sleep(2.0)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=30)
    finally:
        sitl.stop()
    assert proc.returncode == 0 and "ended (signal)" in out
    sent = _sent(log_dir, SETPOINT)
    assert sent[-1][1].vx == 0.0 and sent[-1][1].vy == 0.0 and sent[-1][1].vz == 0.0
    assert json.loads((log_dir / "summary.json").read_text())["exit_reason"] == "signal"


@pytest.mark.parametrize(
    "source", ["/dev/video9", "file:/nonexistent.mp4", "http://127.0.0.1:9/stream.mjpg", "what"]
)
def test_a_camera_that_fails_to_open_is_an_error(source):
    from beesight.companion.loop.camera import CameraError, open_camera

    with pytest.raises(CameraError):
        open_camera(source)


def test_replay_of_a_recorded_flight_gives_the_live_series(tmp_path):
    """Live: the companion flies with the SITL camera and records what it saw. Replay: the
    file through the file source. The live run stamps frames on arrival (wall-clock jitter of
    a few ms on 100 ms, more on a loaded machine) where the file has exact 10 fps times, and
    flow is displacement over that interval: so each live value is brought to the file's
    interval (times its own interval / 0.1 s, where unsaturated), and then the scaled flow
    (0-10) agrees to 0.5 on 95% of frames and 0.15 in the median."""
    import csv

    from beesight.companion.config import load_config
    from beesight.companion.replay import replay

    cfg_file = tmp_path / "no_motion.toml"  # the file carries no body rates or velocity
    cfg_file.write_text(
        "[vision.derotation]\nenabled = false\n[vision.sidestep_compensation]\nenabled = false\n"
    )
    sitl = Sitl(tmp_path)
    video = tmp_path / "flight.avi"
    proc, log_dir = fly(
        sitl,
        tmp_path,
        "--takeoff",
        "1.5",
        "--duration",
        "8",
        "--record",
        str(video),
        "--config",
        str(cfg_file),
    )
    try:
        out, _ = proc.communicate(timeout=60)
    finally:
        sitl.stop()
    assert proc.returncode == 0, out
    with open(log_dir / "frames.csv") as fh:
        live = list(csv.DictReader(fh))  # a row per frame processed, recorded in that order
    rows = replay(str(video), load_config(cfg_file))
    assert abs(len(rows) - len(live)) <= 1 and len(rows) > 60
    diffs = []
    for prev, a, b in zip(live, live[1:], rows[1:], strict=False):
        if not a["left"] or "left" not in b:  # no flow (first frame, a burst restart)
            continue
        if int(a["frame"]) != int(prev["frame"]) + 1:
            continue  # the flow spans frames the camera dropped: not the file's interval
        interval_s = float(a["capture_s"]) - float(prev["capture_s"])
        for k in ("left", "middle", "right"):
            if float(a[k]) < 9.5 and b[k] < 9.5:  # saturated values say nothing of the scale
                diffs.append(abs(float(a[k]) * interval_s / 0.1 - b[k]))
    assert len(diffs) > 2 * 60
    diffs = np.array(diffs)
    assert np.percentile(diffs, 95) <= 0.5 and np.median(diffs) <= 0.15, (
        np.percentile(diffs, 95),
        np.median(diffs),
    )


def test_example_mission_flies_against_the_sitl(tmp_path):
    import subprocess
    import sys

    sitl = Sitl(tmp_path, world="pillars")
    try:
        res = subprocess.run(
            [
                sys.executable,
                "config/missions/until_goal.py",
                "--connect",
                f"udpout:127.0.0.1:{sitl.udp}",
                "--camera",
                sitl.camera_url,
                "--log-dir",
                str(tmp_path / "mission"),
            ],
            capture_output=True,
            text=True,
            timeout=240,
        )
    finally:
        summary = sitl.stop()
    assert res.returncode == 0, res.stdout + res.stderr
    assert "mission: ExitReason.CONDITION" in res.stdout, "25 m north: the script's condition"
    assert summary["collisions"] == []
    assert summary["final_position_ned_m"][0] > 24.0
