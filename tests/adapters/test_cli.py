import subprocess
import sys
from pathlib import Path


def beesight(*args: str, timeout: float = 120) -> str:
    """``beesight ARGS`` as a user runs it (a fresh process); its stdout, failing on an
    error exit."""
    return subprocess.run(
        [sys.executable, "-m", "beesight.companion.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=True,
    ).stdout


def test_bench_vision_prints_a_row_per_method():
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "beesight.companion.cli",
            "bench",
            "vision",
            "--frames",
            "3",
            "--methods",
            "lucas_kanade",
            "dis",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    lines = out.splitlines()
    assert any(line.startswith("lucas_kanade") for line in lines)
    assert any(line.startswith("dis") for line in lines)
    assert "EPE px" in out


def test_config_error_is_a_clean_message(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[camera]\nhfov_deg = 500\n")
    res = subprocess.run(
        [sys.executable, "-m", "beesight.companion.cli", "bench", "vision", "--config", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2
    assert "camera.hfov_deg" in res.stderr and "Traceback" not in res.stderr


def test_world_preview_writes_view_and_map(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "beesight.companion.cli",
            "world",
            "preview",
            "turn_corridor",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    import cv2

    view = cv2.imread(str(tmp_path / "turn_corridor_view.png"))
    top = cv2.imread(str(tmp_path / "turn_corridor_map.png"))
    assert view.shape == (400, 640, 3) and view.std() > 5
    assert top is not None and top.shape[0] > 200
    assert "turn_corridor_map.png" in out


def test_world_list_names_every_builtin_world():
    out = beesight("world", "list", timeout=60)
    for name in ("maze", "pillars", "dynamic", "dark_room", "zigzag"):
        assert name in out


def test_bench_render_prints_every_world():
    out = beesight("bench", "render", "--frames", "4", timeout=120)
    assert "straight_corridor" in out and "ms/frame" in out


def test_sitl_command_runs_and_writes_a_tlog(tmp_path):
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "beesight.companion.cli",
            "sitl",
            "--world",
            "pillars",
            "--lockstep",
            "--duration",
            "5",
            "--udp",
            f"udpin:127.0.0.1:{port}",
            "--tcp",
            "",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert "ended (duration) at t=5.0 s" in res.stdout
    from beesight.companion.mavlink.dialect import mavutil

    log = mavutil.mavlink_connection(str(tmp_path / "sitl.tlog"))
    first = log.recv_match(type="HEARTBEAT")
    assert first is not None and first.autopilot == 3


def test_bench_sitl_prints_real_time_factors():
    out = beesight("bench", "sitl", "--seconds", "1", timeout=180)
    assert "hover, physics only" in out
    flight = next(line for line in out.splitlines() if line.startswith("lockstep flight"))
    assert float(flight.split()[-1].rstrip("x")) > 0
    stages = out.splitlines()[-9:]
    assert "companion: vision pipeline" in stages[2] and stages[-1].split()[0] == "total"


def test_bench_sitl_against_another_checkout_flies_both_side_by_side():
    """--against a source folder (here this very checkout): both sides fly, alternating, and
    the ratio of the medians is printed."""
    repo = str(Path(__file__).resolve().parents[2])
    out = beesight(
        "bench", "sitl", "--seconds", "1", "--against", repo, "--rounds", "1", timeout=300
    )
    flights = [line for line in out.splitlines() if line.startswith("lockstep flight")]
    assert len(flights) == 2 and "this checkout" in flights[0] and repo in flights[1]
    assert f"this checkout / {repo}:" in out.splitlines()[-1]


def test_bench_companion_prints_latency_with_logs_off_on_and_a_viewer_attached():
    out = beesight("bench", "companion", "--seconds", "3", timeout=300)
    assert "frame -> setpoint median (ms)" in out and "p99" in out
    header = next(line for line in out.splitlines() if "mcap + live viewer" in line)
    assert "logs off" in header and "flight.mcap" in header
    images = next(line for line in out.splitlines() if "viewer: images per s" in line).split()
    assert images[-3:-1] == ["-", "-"] and float(images[-1]) > 0, "only the viewer's column"


def test_sim_writes_a_run_folder_with_report(tmp_path):
    out = tmp_path / "run"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "beesight.companion.cli",
            "sim",
            "--world",
            "straight_corridor",
            "--duration",
            "6",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=180,
        check=True,
    )
    assert "report:" in res.stdout
    for name in (
        "config.toml",
        "frames.csv",
        "trajectory.csv",
        "sim.tlog",
        "metrics.json",
        "report.html",
        "flight.mcap",
        "foxglove-layout.json",
        "sitl.json",
        "map.npz",
    ):
        assert (out / name).is_file(), name
    import json

    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["collided"] is False and metrics["flight_time_s"] > 5.0
    html = (out / "report.html").read_text()
    assert "id=verdict" in html and "closest approach to anything" in html
    assert "min_clearance_m" not in html, "labels, not raw keys"
    from beesight.companion.mavlink.dialect import mavutil

    log = mavutil.mavlink_connection(str(out / "sim.tlog"))
    kinds = set()
    while (m := log.recv_match()) is not None:
        kinds.add(m.get_type())
    assert {"SET_POSITION_TARGET_LOCAL_NED", "HEARTBEAT", "COMMAND_LONG"} <= kinds


def test_sim_processes_flies_as_deployed(tmp_path):
    import json

    out = tmp_path / "proc"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "beesight.companion.cli",
            "sim",
            "--processes",
            "--duration",
            "6",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=180,
        check=True,
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["collided"] is False and metrics["exit_reason"] == "duration"
    assert metrics["latency_ms_p99"] is not None
    for name in (
        "sitl/sitl.tlog",
        "sitl/trajectory.csv",
        "fly/frames.csv",
        "fly/companion.tlog",
        "fly/flight.mcap",
        "sitl.json",
        "report.html",
    ):
        assert (out / name).is_file(), name


def test_body_velocity_uses_the_full_attitude():
    import numpy as np

    from beesight.companion.mavlink.autopilot_state import AutopilotState
    from beesight.vision.frames import rotation_world_from_body

    st = AutopilotState(
        roll_rad=0.2, pitch_rad=-0.1, yaw_rad=1.1, velocity_ned_m_s=(1.0, 0.5, -0.2)
    )
    r = rotation_world_from_body(0.2, -0.1, 1.1)
    np.testing.assert_allclose(st.body_velocity_m_s(), r.T @ np.array([1.0, 0.5, -0.2]))


def test_bench_control_prints_each_model_and_the_frontal_stage_cost():
    out = beesight("bench", "control", "--samples", "50", timeout=240)
    assert all(m in out for m in ("center_flying", "center_flying_speed", "turn_at_threshold"))
    frontal = [line for line in out.splitlines() if line.startswith("frontal stage:")]
    assert frontal and "ms a frame median" in frontal[0], out
    points = int(frontal[0].split(" points remembered")[0].split()[-1])
    assert points > 200, frontal  # the memory filled: the figure is for a working stage
