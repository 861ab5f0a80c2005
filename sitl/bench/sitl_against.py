"""``beesight bench sitl --against REV``: the lockstep flight of this checkout and of another
(a source folder, or a git revision checked out into a temporary worktree), side by side in
one run: each flight in its own process on one core, the two alternating ``rounds`` times, so
a machine's slow minutes fall on both. Each side flies its own defaults."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

from beesight.config.errors import BeesightError

PACKAGES = ("config", "vision", "control", "companion", "sitl")

# the child: runs in either checkout (``_flight`` has the same signature in both)
_CHILD = """
import dataclasses, json, sys
from beesight.sitl.bench import sitl as b
from beesight.sitl.config import load_sim_config
from beesight.sitl.world.files import load_world
cfg = load_sim_config(None)
t = b._flight(load_world(cfg.sitl.world), cfg, float(sys.argv[1]))
print("BEESIGHT-TIMING " + json.dumps(dataclasses.asdict(t)))
"""


def _repo_root() -> Path:
    return Path(__file__).resolve().parents[2]


@contextmanager
def _source(against: str):
    """A folder holding ``against``'s source packages: the folder itself, or a worktree."""
    path = Path(against)
    if path.is_dir():
        yield path
        return
    with tempfile.TemporaryDirectory(prefix="beesight-against-") as tmp:
        tree = Path(tmp) / "tree"
        root = _repo_root()
        done = subprocess.run(
            ["git", "-C", str(root), "worktree", "add", "--detach", str(tree), against],
            capture_output=True,
            text=True,
        )
        if done.returncode != 0:
            raise BeesightError(
                f"--against {against}: not a folder, nor a revision of {root}: "
                f"{done.stderr.strip()}"
            )
        try:
            yield tree
        finally:
            subprocess.run(
                ["git", "-C", str(root), "worktree", "remove", "--force", str(tree)],
                capture_output=True,
            )


def _import_root(source: Path, tmp: Path) -> Path:
    """A folder on which ``import beesight.*`` finds ``source``'s packages."""
    missing = [p for p in PACKAGES if not (source / p).is_dir()]
    if missing:
        raise BeesightError(f"--against {source}: not a beesight checkout (no {missing[0]}/)")
    pkg = tmp / "beesight"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    for p in PACKAGES:
        (pkg / p).symlink_to((source / p).resolve())
    return tmp


def _fly(seconds: float, import_root: Path | None) -> dict:
    env = dict(os.environ)
    if import_root is not None:
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(import_root), env.get("PYTHONPATH")]))
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, str(seconds)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tempfile.gettempdir(),
    )
    for line in done.stdout.splitlines():
        if line.startswith("BEESIGHT-TIMING "):
            return json.loads(line.split(" ", 1)[1])
    raise BeesightError(f"a lockstep flight failed:\n{done.stderr[-2000:]}")


def compare(against: str, seconds: float, rounds: int) -> None:
    from beesight.sitl.bench.sitl import FlightTiming, print_stages

    with _source(against) as source, tempfile.TemporaryDirectory() as tmp:
        root = _import_root(source, Path(tmp))
        runs: dict[str, list[dict]] = {"this checkout": [], against: []}
        for i in range(rounds):
            for name, path in (("this checkout", None), (against, root)):
                t = _fly(seconds, path)
                runs[name].append(t)
                sys.stderr.write(
                    f"\r  round {i + 1}/{rounds}: {name} {t['real_time_factor']:.1f}x     "
                )
        sys.stderr.write("\n")
    factors = {}
    for name, ts in runs.items():
        factors[name] = statistics.median(t["real_time_factor"] for t in ts)
        each = ", ".join(f"{t['real_time_factor']:.1f}" for t in ts)
        print(f"{'lockstep flight, one core':<30}{factors[name]:>11.1f}x  {name} (rounds: {each})")
    for name, ts in runs.items():
        best = max(ts, key=lambda t: t["real_time_factor"])
        stages = best.get("stages_ms") or {  # an older checkout: its four coarse stages
            "render": best["render_ms"],
            "companion vision + control (+ link in)": best["vision_control_ms"],
            "physics + autopilot": best["physics_ms"],
            "other": best["other_ms"],
        }
        timing = FlightTiming(best["real_time_factor"], stages)
        print_stages(timing, f", {name} (its fastest round)")
    ratio = factors["this checkout"] / factors[against]
    print(f"\nthis checkout / {against}: {ratio:.2f}x (medians of {rounds} alternating rounds)")
