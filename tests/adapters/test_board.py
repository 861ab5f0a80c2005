"""The companion's board adapters as the field has them: video files played at their own
rate, cameras that drop and come back, heartbeats while waiting."""

import contextlib
import math
import socket
import threading
import time

import cv2
import numpy as np
import pytest

from beesight.companion.loop.camera import OpenCvCamera, read_video
from beesight.companion.loop.run_logs import STATES_FILE, read_states
from beesight.sitl.flights.ports import free_port
from beesight.sitl.render.mjpeg import MjpegServer
from beesight.sitl.render.synthetic import photo_texture, to_bgr
from tests.process_helpers import Sitl, fly, pipe_bytes


def _write_video(path, frames=30, fps=10.0, size=(320, 200)):
    tex = to_bgr(photo_texture("gravel", (size[0] + 2 * frames, size[1])))
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    for i in range(frames):
        w.write(np.ascontiguousarray(tex[:, 2 * i : 2 * i + size[0]]))
    w.release()


def test_a_file_plays_at_its_own_rate_stamped_on_the_loops_clock(tmp_path):
    video = tmp_path / "clip.avi"
    _write_video(video, frames=30, fps=10.0)
    cam = OpenCvCamera(f"file:{video}")
    t0 = time.monotonic()
    stamps = []
    while time.monotonic() - t0 < 1.05:
        cam.wait(0.05)
        if (f := cam.latest()) is not None:
            stamps.append(f.timestamp_s)
    cam.close()
    assert 9 <= len(stamps) <= 12, "10 fps, not as fast as it decodes"
    assert all(abs(s - t) < 1.2 for s, t in zip(stamps, [t0] * len(stamps), strict=True))
    gaps = np.diff(stamps)
    assert np.median(gaps) == pytest.approx(0.1, abs=0.02)
    assert len(list(read_video(str(video)))) == 30, "replay still reads every frame"


def test_a_stream_that_drops_for_1_5_s_is_reconnected(tmp_path):
    port = free_port(socket.SOCK_STREAM)
    img = to_bgr(photo_texture("brick", (320, 200)))
    server = MjpegServer("127.0.0.1", port)
    stop = {"flag": False}

    def feed(srv):
        k = 0
        while not stop["flag"] and not srv._closed:
            srv.publish(np.roll(img, k, axis=1), k * 0.1)
            k += 2
            time.sleep(0.05)

    threading.Thread(target=feed, args=(server,), daemon=True).start()
    cam = OpenCvCamera(f"http://127.0.0.1:{port}/stream.mjpg")
    try:
        assert _frames_within(cam, 1.0) > 5
        server.close()
        time.sleep(1.5)
        server = MjpegServer("127.0.0.1", port)
        threading.Thread(target=feed, args=(server,), daemon=True).start()
        assert _frames_within(cam, 4.0) > 5, "frames again after the outage"
        assert cam.reconnects >= 1 and cam.alive
    finally:
        stop["flag"] = True
        cam.close()
        server.close()


def _frames_within(cam, seconds):
    n, t0 = 0, time.monotonic()
    while time.monotonic() - t0 < seconds:
        cam.wait(0.05)
        n += cam.latest() is not None
    return n


def test_a_recorded_corridor_flies_20_s_from_a_file_without_a_camera_handover(tmp_path):
    """The video is the corridor as the camera sees it flying down the middle at 0.9 m/s."""
    from beesight.sitl.config import load_sim_config
    from beesight.sitl.render.camera import VirtualCamera
    from beesight.sitl.world.files import load_world

    cfg = load_sim_config()
    world = load_world("straight_corridor")
    cam = VirtualCamera(world, cfg.camera, cfg.sitl.camera, np.random.default_rng(0))
    video = tmp_path / "corridor.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (320, 200))
    for i in range(260):
        w.write(cam.render((0.09 * i, 0.0, -1.5), 0.0, 0.0, 0.0, 0.1 * i).bgr)
    w.release()
    cam.release()
    sitl = Sitl(tmp_path, camera=False)
    proc, log_dir = fly(
        sitl, tmp_path, "--takeoff", "1.5", "--duration", "20", camera=f"file:{video}"
    )
    try:
        out, _ = proc.communicate(timeout=90)
    finally:
        sitl.stop()
    assert proc.returncode == 0 and "ended (duration)" in out, out[-2000:]
    log = (log_dir / "companion.log").read_text()
    assert "camera_lost" not in log and "stale_frame" not in log, log[-2000:]
    rows = (log_dir / "frames.csv").read_text().splitlines()
    assert len(rows) > 180, "about 10 frames a second for 20 s"
    assert not math.isnan(float(rows[-1].split(",")[3])), "flow measured to the end"


class CuttableCamera:
    """A relay to the SITL camera that can be cut: open connections closed and new ones
    refused for a while, as a USB camera unplugged or an RTSP server restarting."""

    def __init__(self, target_port):
        self.target = target_port
        self.port = free_port(socket.SOCK_STREAM)
        self.conns = []
        self.up = threading.Event()
        self.up.set()
        self._listen()

    def _listen(self):
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", self.port))
        self.sock.listen(4)
        threading.Thread(target=self._serve, args=(self.sock,), daemon=True).start()

    def _serve(self, sock):
        while True:
            try:
                client, _ = sock.accept()
            except OSError:
                return
            upstream = socket.create_connection(("127.0.0.1", self.target))
            self.conns += [client, upstream]
            for a, b in ((client, upstream), (upstream, client)):
                threading.Thread(target=pipe_bytes, args=(a, b), daemon=True).start()

    def cut(self, seconds):
        with contextlib.suppress(OSError):
            self.sock.shutdown(socket.SHUT_RDWR)  # wakes the accept() blocked on it
        self.sock.close()
        for c in self.conns:
            with contextlib.suppress(OSError):
                c.shutdown(socket.SHUT_RDWR)
            c.close()
        self.conns = []
        time.sleep(seconds)
        self._listen()

    @property
    def url(self):
        return f"http://127.0.0.1:{self.port}/stream.mjpg"


def test_a_short_camera_outage_holds_and_resumes_a_long_one_hands_over(tmp_path):
    sitl = Sitl(tmp_path)
    camera = CuttableCamera(sitl.camera_port)
    proc, log_dir = fly(sitl, tmp_path, "--takeoff", "1.5", "--duration", "40", camera=camera.url)
    try:
        from tests.process_helpers import wait_for_line

        wait_for_line(proc, "engaged", timeout_s=60)
        time.sleep(2.0)
        camera.cut(1.5)  # shorter than camera_lost_s (2 s): hold, reconnect, go on
        time.sleep(4.0)
        camera.cut(5.0)  # longer: the camera-lost action (BRAKE) and exit
        out, _ = proc.communicate(timeout=60)
    finally:
        sitl.stop()
    assert "ended (camera_lost)" in out, out[-2000:]
    assert "reconnected" in (log_dir / "companion.log").read_text()
    states = read_states(log_dir / STATES_FILE)  # the failsafe's changes, typed
    changes = [(r["from"], r["to"]) for r in states]
    short = changes.index(("engaged", "stale_frame"))
    assert ("stale_frame", "engaged") in changes[short:], "held, then engaged again"
    assert changes[-1] == ("stale_frame", "camera_lost"), changes
    assert states[-1]["action"] == "switch_mode"
    assert [r["t_s"] for r in states] == sorted(r["t_s"] for r in states)


def test_compiled_surfaces_are_cached_on_disk_by_model_content(tmp_path):
    import dataclasses
    import shutil

    from beesight.companion.config import load_config
    from beesight.control import controller
    from beesight.control.model import model_path

    model = tmp_path / "m.toml"
    shutil.copy(model_path("center_flying_speed"), model)
    cfg = dataclasses.replace(load_config(None).control, model=str(model))
    cache = tmp_path / "cache"
    controller._COMPILED.clear()  # an earlier test may have compiled the same content
    a = controller.build_evaluator(cfg, cache_dir=cache)
    (stored,) = cache.iterdir()
    controller._COMPILED.clear()
    b = controller.build_evaluator(cfg, cache_dir=cache)
    assert b.compile_time_s == 0.0, "restored, not compiled"
    grid = [(x, y) for x in np.linspace(0, 10, 7) for y in np.linspace(0, 10, 7)]
    assert all(a.evaluate(v) == b.evaluate(v) for v in grid)
    model.write_text(model.read_text() + "\n# edited\n")  # new content: a new key
    controller._COMPILED.clear()
    c = controller.build_evaluator(cfg, cache_dir=cache)
    assert c.compile_time_s > 0.0 and len(list(cache.iterdir())) == 2
    stored.write_bytes(b"not a surface")  # damaged: compiled again, not a crash
    model.write_text(model.read_text()[: -len("\n# edited\n")])
    controller._COMPILED.clear()
    assert controller.build_evaluator(cfg, cache_dir=cache).compile_time_s > 0.0


def test_a_flight_over_a_serial_link_on_a_pty(tmp_path):
    """``beesight sitl --serial pty``: the simulated autopilot on one side of a
    pseudo-terminal pair; ``beesight fly`` on the other as on a flight controller's UART at
    921600 baud (pyserial, as on a board). Separate processes, real time."""
    import json
    import re

    from tests.process_helpers import beesight

    camera_port = free_port(socket.SOCK_STREAM)
    sitl = beesight(
        "sitl", "--udp", "", "--tcp", "", "--serial", "pty",
        "--camera-port", str(camera_port), "--out", str(tmp_path / "sitl"),
    )  # fmt: skip
    banner = sitl.stdout.readline()
    port = re.search(r"serial (/dev/pts/\d+)", banner)
    assert port, banner
    fly_proc = beesight(
        "fly", "--connect", f"{port.group(1)},921600",
        "--camera", f"http://127.0.0.1:{camera_port}/stream.mjpg",
        "--takeoff", "1.5", "--duration", "10", "--log-dir", str(tmp_path / "fly"),
    )  # fmt: skip
    try:
        out, _ = fly_proc.communicate(timeout=90)
    finally:
        sitl.send_signal(2)
        sitl.wait(timeout=20)
    assert fly_proc.returncode == 0 and "ended (duration)" in out, out[-2000:]
    summary = json.loads((tmp_path / "sitl" / "sitl_summary.json").read_text())
    assert summary["collisions"] == [] and summary["final_position_ned_m"][0] > 4.0, summary
    assert summary["server"].get("bad_data", 0) == 0, "a clean byte stream both ways"
    fly = json.loads((tmp_path / "fly" / "summary.json").read_text())
    assert fly["frames"] > 60 and fly["link"]["rx_lost"] == 0, fly


def test_what_a_device_refuses_is_reported():
    from beesight.companion.loop.camera import DeviceRequest, fourcc_text, refused_settings

    asked = DeviceRequest(320, 200, 10.0, "MJPG")
    assert refused_settings(asked, asked) == []
    got = DeviceRequest(640, 480, 30.0, "YUYV")
    assert refused_settings(asked, got) == [
        "size 320x200 asked, 640x480 given",
        "10 fps asked, 30 given",
        "pixel format MJPG asked, YUYV given",
    ]
    assert fourcc_text(cv2.VideoWriter_fourcc(*"MJPG")) == "MJPG"


def _two_frames_then_a_burst(burst_fraction=None):
    """Hovering in the corridor: the loop takes a frame, then the next one stamped 13 ms later
    (a stream's buffer draining at start-up: both arrive at once, though captured a frame
    period apart). The loop's flow for the second frame."""
    import dataclasses

    from beesight.companion.loop import frame_timing
    from beesight.companion.loop.avoidance import AvoidanceLoop
    from beesight.sitl.flights.sim import configure
    from tests.sitl_helpers import hovering

    rig, mission = hovering(configure(None, "straight_corridor", None, None, 0, nominal=True))
    cfg = mission.cfg
    loop = AvoidanceLoop(cfg, rig.link, rig.camera, print_status=False)
    frames = []
    while len(frames) < 3:
        rig.camera.wait(0.2)
        f = rig.camera.latest()
        if f is not None:
            frames.append(f)
    saved = frame_timing.BURST_FRACTION, frame_timing.SKIP_FRACTION
    if burst_fraction is not None:  # neither read as a burst nor skipped as too soon
        frame_timing.BURST_FRACTION = frame_timing.SKIP_FRACTION = burst_fraction
    try:
        loop._process(frames[0])
        loop._process(frames[1])  # a normal interval: flow
        normal = loop.last_flow
        loop._process(dataclasses.replace(frames[2], timestamp_s=frames[1].timestamp_s + 0.013))
        burst = loop.last_flow
    finally:
        frame_timing.BURST_FRACTION, frame_timing.SKIP_FRACTION = saved
        mission.close()
        rig.runner.close()
    return loop, normal, burst


def test_frames_in_a_burst_restart_the_flow():
    loop, normal, burst = _two_frames_then_a_burst()
    assert loop.stats.burst_frames == 1 and burst is None and normal is not None, "no flow measured"
    # without the rule the flow over the 13 ms the stamps say reads ~8x too fast
    loop, normal, burst = _two_frames_then_a_burst(burst_fraction=0.0)
    assert loop.stats.burst_frames == 0
    assert burst.middle.magnitude_px_s > 4.0 * max(normal.middle.magnitude_px_s, 1.0)
