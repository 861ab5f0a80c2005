"""The README and the docs' quick start say what to run: every ``sh`` block runs as written
(each a bash script, ``set -e``, in a fresh folder), and the README stays a README."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BLOCK = re.compile(r"^```sh\n(.*?)^```", re.S | re.M)
# CI ran the installer before the tests, and the test command is this very run
ALREADY_RUN = ("bash .ci/install && ", "bash .ci/install")
THIS_RUN = "python3 -m pytest"


def blocks(path: Path) -> list[str]:
    """The ``sh`` blocks of ``path``, without comments, the installer and the test command."""
    out = []
    for block in BLOCK.findall(path.read_text()):
        lines = []
        for line in block.splitlines():
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            for prefix in ALREADY_RUN:
                line = line.removeprefix(prefix)
            if line.strip() and not line.startswith(THIS_RUN):
                lines.append(line)
        if lines:
            out.append("\n".join(lines))
    return out


DOCUMENTED = [
    pytest.param(path, k, script, id=f"{path.name}-{k}")
    for path in (REPO / "README.md", REPO / "docs" / "quickstart.md")
    for k, script in enumerate(blocks(path))
]


def test_the_readme_is_short_and_the_docs_hold_the_rest():
    assert len((REPO / "README.md").read_text().splitlines()) <= 250
    nav = (REPO / "mkdocs.yml").read_text()
    for page in (REPO / "docs").glob("*.md"):
        assert page.name in nav, f"{page.name} is not in mkdocs.yml's nav"
    assert len(DOCUMENTED) >= 4, "the two commands' flight, the fly, the mission, the quick start"


@pytest.mark.parametrize(("path", "k", "script"), DOCUMENTED)
def test_a_documented_command_runs_as_written(path, k, script, tmp_path):
    res = subprocess.run(
        # a background process (the SITL) never outlives its block, however the block ends
        ["bash", "-c", "set -e\ntrap 'kill $(jobs -p) 2>/dev/null || true' EXIT\n" + script],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, f"{path.name} block {k}:\n{script}\n{res.stdout[-2000:]}"
    assert "Traceback" not in res.stdout + res.stderr, res.stderr[-2000:]
    if "beesight sim" in script or "beesight report" in script:
        assert list(tmp_path.glob("runs/*/report.html")), "the run folder's report"


REF = re.compile(
    r":(?:mod|func|class|meth):`~?((?:beesight\.)?(?:companion|control|vision|sitl|config)"
    r"\.[A-Za-z_.]+)`"
)


def _resolves(ref: str) -> bool:
    """``ref`` (with or without ``beesight.``) names a module, or an attribute of one."""
    import importlib

    parts = (ref if ref.startswith("beesight.") else f"beesight.{ref}").split(".")
    for i in range(len(parts), 1, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError as e:
            if not (e.name or "").startswith("beesight."):
                raise  # a dependency missing, not a name of ours: say so
            continue
        try:
            for name in parts[i:]:
                obj = getattr(obj, name)
        except AttributeError:
            return False
        return True
    return False


def test_every_cross_reference_in_a_docstring_names_what_exists():
    """A module moved (companion/ by role) leaves no docstring pointing at where it was."""
    stale = []
    for folder in ("companion", "control", "vision", "sitl", "config"):
        for path in sorted((REPO / folder).rglob("*.py")):
            for ref in REF.findall(path.read_text()):
                if not _resolves(ref):
                    stale.append(f"{path.relative_to(REPO)}: {ref}")
    assert not stale, stale
