import subprocess
import sys


def test_bench_vision_prints_a_row_per_method():
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "companion.cli",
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
        [sys.executable, "-m", "companion.cli", "bench", "vision", "--config", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2
    assert "camera.hfov_deg" in res.stderr and "Traceback" not in res.stderr
