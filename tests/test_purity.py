"""The algorithm cores import no transport, no visualisation and no clock."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "services"
# the planner's core is rooms of one idea each (its decision: decide.py), all but its shell;
# what services share (services/shared/) is pure throughout
PLANNER = sorted(set((ROOT / "planner").glob("*.py")) - {ROOT / "planner" / n for n in ("service.py", "__init__.py")})
SHARED = sorted((ROOT / "shared").glob("*.py"))
CORES = sorted(ROOT.glob("*/core.py")) + PLANNER + SHARED + [
    ROOT / "sonar" / "beams.py", ROOT / "instruments" / "nmea.py", ROOT / "estimator" / "kalman.py",
    ROOT / "monitor" / "rotation.py", ROOT / "monitor" / "chart.py"]
CORE_OF = {"planner": "decide.py"}
FORBIDDEN = {"zenoh", "rerun", "time", "datetime", "socket", "os", "threading", "subprocess", "asyncio"}


@pytest.mark.parametrize("path", CORES, ids=lambda p: str(p.relative_to(ROOT)))
def test_core_imports(path):
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.add(node.module.split(".")[0])
        elif isinstance(node, ast.ImportFrom) and node.level > 0 and node.module:
            assert not node.module.startswith("shell"), f"{path} imports the shell"
    assert not names & FORBIDDEN, f"{path} imports {names & FORBIDDEN}"


def test_every_service_has_a_core_or_is_a_shell_by_nature():
    for d in ROOT.iterdir():
        if d.is_dir() and (d / "service.py").exists() and d.name != "monitor":
            assert (d / CORE_OF.get(d.name, "core.py")).exists(), f"{d.name} has no pure core"


def test_no_function_in_services_is_over_80_lines():
    """A function longer than a screen holds more than one idea: it is split where they part."""
    long = []
    for path in sorted(ROOT.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno >= 80:
                long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}, {node.end_lineno - node.lineno + 1}")
    assert not long, long


def test_the_planner_shell_is_thin():
    """Its decisions are in the cores (decide, scene): the shell decodes, calls, publishes."""
    assert len((ROOT / "planner" / "service.py").read_text().splitlines()) < 250
