"""The distribution as a user installs it: the wheel, alone, in a fresh virtual environment
beside python-control (whose import name, ``control``, is the one beesight's own stage used to
clash with), far from the checkout."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("config", "vision", "control", "companion", "sitl")


def _run(cmd: list[str], cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=900)
    if check and res.returncode != 0:
        pytest.fail(
            f"{' '.join(cmd)} -> {res.returncode}\n{res.stdout[-3000:]}{res.stderr[-3000:]}"
        )
    return res


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel built from a copy of the source (a build folder left in the checkout by an
    earlier build would otherwise end up in it)."""
    src = tmp_path_factory.mktemp("src") / "beesight"
    junk = ("build", "dist", "runs", "*.egg-info", "__pycache__", ".*")
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(*junk))
    out = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)], out)
    (whl,) = out.glob("beesight-*.whl")
    return whl


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    """A fresh venv (no system site-packages, so not the checkout's editable install) with the
    wheel's plain install (no extras) and python-control."""
    root = tmp_path_factory.mktemp("venv")
    _run([sys.executable, "-m", "venv", str(root)], root)
    _run([str(root / "bin" / "python"), "-m", "pip", "install", "-q", str(wheel), "control"], root)
    return root


def test_wheel_holds_every_module_and_the_package_data(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for top in PACKAGES:
        for path in (REPO / top).rglob("*"):
            if "__pycache__" in path.parts or path.is_dir():
                continue
            if path.suffix in (".py", ".toml", ".xml", ".service", ".parm", ".params"):
                rel = path.relative_to(REPO).as_posix()
                assert f"beesight/{rel}" in names, f"{rel} is not in the wheel"
    assert not any(n.split("/")[0] in PACKAGES for n in names), "a bare top-level package"


def test_installs_beside_python_control_and_flies_from_the_wheel_alone(venv, tmp_path):
    py = str(venv / "bin" / "python")
    # both import: python-control's `control` and beesight's stage, each its own
    res = _run(
        [
            py,
            "-c",
            "import control, beesight.control.controller as c, beesight.companion.config as k;"
            "print(control.__file__); print(c.__file__);"
            "from beesight.control.model import load_model;"
            "cfg = k.load_config(); load_model(cfg.control.model);"
            "print(cfg.control.model, k.DEFAULT_CONFIG_PATH)",
        ],
        tmp_path,
    )
    control_file, ours, model_line = res.stdout.splitlines()
    assert "site-packages/control/" in control_file
    assert "site-packages/beesight/control/controller.py" in ours
    assert str(REPO) not in res.stdout, "imported from the checkout, not the wheel"
    assert "site-packages/beesight/config/default.toml" in model_line

    fly = _run([str(venv / "bin" / "beesight"), "fly", "--help"], tmp_path)
    assert "--connect" in fly.stdout and "--camera" in fly.stdout

    user = tmp_path / "mine.toml"
    user.write_text("[control]\nmodel = 'turn_at_threshold'\n")
    show = _run([str(venv / "bin" / "beesight"), "config", "show", "--config", str(user)], tmp_path)
    assert 'model = "turn_at_threshold"' in show.stdout and "[sitl]" in show.stdout

    # the SITL's commands are listed, and say which extra they need
    sim = _run([str(venv / "bin" / "beesight"), "sim"], tmp_path, check=False)
    assert sim.returncode == 2
    assert "pip install 'beesight[sim]'" in sim.stderr and "jsbsim" in sim.stderr
    assert "Traceback" not in sim.stderr


def test_the_unit_tests_pass_on_the_plain_install_with_pytest_alone(venv, tmp_path):
    """``pytest tests/unit``: the quick loop needs no SITL extra (no JSBSim, moderngl,
    scikit-image, matplotlib), only the board's install and pytest."""
    py = str(venv / "bin" / "python")
    _run([py, "-m", "pip", "install", "-q", "pytest"], tmp_path)
    missing = _run([py, "-c", "import jsbsim"], tmp_path, check=False)
    assert missing.returncode != 0, "the venv has the plain install only"
    res = _run(
        [py, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/unit"], REPO, check=False
    )
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    assert " passed" in res.stdout.splitlines()[-1]
