"""The pure/impure import boundary, enforced mechanically (house rule 1).

Pure modules may not import anything that reaches a socket, a clock, a thread, a random source, a
logger or zenoh; the tug's domain core may not even import pymavlink; the simulator may not import
the tug's controller, estimator or node, so the two cannot share a misunderstanding.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

IMPURE = {
    "socket", "asyncio", "threading", "multiprocessing", "subprocess", "selectors",
    "zenoh", "time", "random", "logging", "signal", "datetime",
}

# (package directory or module file, forbidden top-level modules)
PURE_RULES: list[tuple[str, set[str]]] = [
    ("tugswarm/core", IMPURE | {"pymavlink", "tugswarm.transport", "tugswarm.codec", "tugswarm.fleet.supervisor"}),
    ("tugswarm/codec", IMPURE | {"tugswarm.transport"}),
    # the simulator's pure modules (docs/sitl.md's module table, and what world.py is made of)
    *((f"sitl/{name}.py", IMPURE) for name in (
        "dynamics", "world", "barge", "contact", "environment", "sensors", "tug_rk4",
        "autopilot", "autopilot_nav", "autopilot_guided", "rover_control", "params", "ahrs",
        "telemetry", "streams", "vehicle", "vehicle_commands",
    )),
    ("tugswarm/fleet/plan.py", IMPURE),
]

# The simulator shares geometry and configuration with tugswarm, nothing of the tug's brain.
SITL_FORBIDDEN = {
    "tugswarm.core.field", "tugswarm.core.estimator", "tugswarm.core.node", "tugswarm.core.modes",
    "tugswarm.core.neighbours", "tugswarm.core.laws", "tugswarm.field", "tugswarm.daemon",
}


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
            names.extend(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def _files(target: str) -> list[Path]:
    path = ROOT / target
    # a renamed or moved module must fail its rule, not pass it by checking nothing
    assert path.exists(), f"{target}: no such module or package (update PURE_RULES)"
    if path.is_dir():
        return sorted(path.rglob("*.py"))
    return [path]


def _violations(files: list[Path], forbidden: set[str]) -> list[str]:
    found = []
    for file in files:
        for name in _imports(file):
            if any(name == bad or name.startswith(bad + ".") for bad in forbidden):
                found.append(f"{file.relative_to(ROOT) if file.is_relative_to(ROOT) else file} imports {name}")
    return found


@pytest.mark.parametrize(("target", "forbidden"), PURE_RULES, ids=[t for t, _ in PURE_RULES])
def test_pure_modules_do_no_io(target: str, forbidden: set[str]) -> None:
    assert _violations(_files(target), forbidden) == []


def test_sitl_never_imports_the_tug_brain() -> None:
    assert _violations(_files("sitl"), SITL_FORBIDDEN) == []


def test_the_checker_catches_a_violation(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import time\nfrom zenoh import Config\n")
    assert len(_violations([bad], IMPURE)) == 3
