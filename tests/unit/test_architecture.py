"""The layout as the architecture: one-way imports between the packages
(config <- vision <- control <- companion <- sitl; nothing imports the SITL), no cycles between
the SITL's sub-packages, modules a reader can hold in their head, and a light control stage."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
LAYERS = ("config", "vision", "control", "companion", "sitl")
MAX_LINES = 400


def _modules(top: str) -> list[Path]:
    """The modules of package ``top`` (the example missions are scripts, not ``config``'s)."""
    return sorted(
        p
        for p in (REPO / top).rglob("*.py")
        if "__pycache__" not in p.parts and (REPO / "config" / "missions") not in p.parents
    )


def _imports(path: Path) -> list[tuple[int, str]]:
    """Every module ``path`` imports, at any depth (a lazy import inside a function counts)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
            out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return out


def test_every_import_of_ours_is_in_the_beesight_namespace():
    bare = []
    for top in (*LAYERS, "tests"):
        for path in _modules(top):
            for line, name in _imports(path):
                if name.split(".")[0] in LAYERS:
                    bare.append(f"{path.relative_to(REPO)}:{line} imports {name}")
    assert not bare, "\n".join(bare)


def test_imports_go_one_way_between_the_packages():
    wrong = []
    for rank, top in enumerate(LAYERS):
        allowed = set(LAYERS[: rank + 1])
        for path in _modules(top):
            for line, name in _imports(path):
                parts = name.split(".")
                if parts[0] == "beesight" and len(parts) > 1 and parts[1] not in allowed:
                    wrong.append(f"{path.relative_to(REPO)}:{line} ({top}) imports {name}")
    missions = REPO / "config" / "missions"
    for path in sorted(missions.glob("*.py")):
        for line, name in _imports(path):
            if name.startswith("beesight.sitl"):
                wrong.append(f"{path.relative_to(REPO)}:{line} (a mission) imports {name}")
    assert not wrong, "\n".join(wrong)


def _sitl_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = defaultdict(set)
    for path in _modules("sitl"):
        rel = path.relative_to(REPO / "sitl").parts
        here = rel[0] if len(rel) > 1 else "(sitl)"
        for _, name in _imports(path):
            parts = name.split(".")
            if parts[:2] == ["beesight", "sitl"] and len(parts) > 3:
                there = parts[2]
                if there != here and (REPO / "sitl" / there).is_dir():
                    graph[here].add(there)
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> list[str] | None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*trail, node, nxt]
            if nxt not in state and (found := visit(nxt, [*trail, node])):
                return found
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node, [])):
            return found
    return None


def test_no_import_cycle_between_the_sitl_sub_packages():
    assert _cycle({"a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]  # the check itself sees one
    assert _cycle(_sitl_graph()) is None


def test_no_module_over_400_lines():
    long = [
        f"{p.relative_to(REPO)}: {n} lines"
        for top in (*LAYERS, "tests")
        for p in _modules(top)
        if (n := len(p.read_text().splitlines())) > MAX_LINES
    ]
    assert not long, "\n".join(long)


def test_the_control_stage_and_the_config_load_without_opencv():
    code = (
        "import sys, beesight.control.shaping, beesight.control.controller, beesight.config.schema;"
        "print(sorted(m for m in ('cv2', 'jsbsim', 'moderngl', 'matplotlib') if m in sys.modules))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "[]"


def test_unit_tests_need_no_sitl():
    """``pytest tests/unit`` runs on the plain install: nothing there imports the SITL."""
    found = [
        f"{path.relative_to(REPO)}:{line} imports {name}"
        for path in sorted((REPO / "tests" / "unit").glob("*.py"))
        for line, name in _imports(path)
        if name.startswith(("beesight.sitl", "tests.")) and not name.startswith("tests.unit.")
    ]
    assert not found, "\n".join(found)


MAX_FUNCTION_LINES = 80
# argparse tables: one add_argument after another, declarative, no logic to split
DECLARATIVE = {"sitl/cli.py:add_commands", "sitl/bench/cli.py:add_bench_commands"}


def test_no_function_over_80_lines_outside_declarative_tables():
    long = []
    for top in LAYERS:
        for path in _modules(top):
            for node in ast.walk(ast.parse(path.read_text())):
                if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    continue
                n = node.end_lineno - node.lineno + 1
                where = f"{path.relative_to(REPO)}:{node.name}"
                if n > MAX_FUNCTION_LINES and where not in DECLARATIVE:
                    long.append(f"{where} ({node.lineno}): {n} lines")
    assert not long, "\n".join(long)


# companion's sub-packages, each importing only those before it (cli and replay: anything)
COMPANION_ROLES = ("base", "mavlink", "loop", "telemetry", "mission", "report")
COMPANION_BASE = ("clock", "settings", "config", "__init__")


def _role(path: Path) -> str:
    rel = path.relative_to(REPO / "companion")
    if len(rel.parts) > 1:
        return rel.parts[0]
    return "base" if rel.stem in COMPANION_BASE else "commands"


def test_the_companions_roles_depend_one_way():
    """mavlink (the adapter) < loop < telemetry < mission < report; the base modules (clock,
    settings, config) import none of them; the commands (cli, replay) may use them all."""
    wrong = []
    for path in _modules("companion"):
        role = _role(path)
        if role == "commands":
            continue
        allowed = set(COMPANION_ROLES[: COMPANION_ROLES.index(role) + 1])
        for line, name in _imports(path):
            parts = name.split(".")
            if parts[:2] != ["beesight", "companion"] or len(parts) < 3:
                continue
            target = parts[2] if parts[2] in COMPANION_ROLES else "base"
            if parts[2] in ("cli", "replay"):
                target = "commands"
            if target not in allowed:
                wrong.append(f"{path.relative_to(REPO)}:{line} ({role}) imports {name}")
    assert not wrong, "\n".join(wrong)


def test_only_the_mavlink_adapter_calls_pymavlink():
    found = [
        f"{path.relative_to(REPO)}:{line} imports {name}"
        for path in _modules("companion")
        if _role(path) != "mavlink"
        for line, name in _imports(path)
        if name.split(".")[0] == "pymavlink"
    ]
    assert not found, "\n".join(found)


def test_the_missions_parts_use_no_private_state_of_the_mission():
    """Navigation, take-off and pre-flight talk to the mission through MissionHost's names:
    nothing private (``m._wait``), and nothing of theirs is set from outside."""
    private = re.compile(r"\b(?:self\.m|m|mission)\._[a-z]\w*")
    found = [
        f"{path.relative_to(REPO)}:{k}: {line.strip()}"
        for path in sorted((REPO / "companion" / "mission").glob("*.py"))
        if path.name != "api.py"
        for k, line in enumerate(path.read_text().splitlines(), 1)
        if private.search(line)
    ]
    assert not found, "\n".join(found)
