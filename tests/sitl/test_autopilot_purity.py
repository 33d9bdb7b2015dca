"""The emulated autopilot's helper modules are as pure as sitl/autopilot.py and sitl/vehicle.py.

tests/test_architecture.py names the two main modules; this extends the same rule (no socket, clock,
thread, random source, logging or zenoh; nothing of the tug's brain) to the modules they are split into.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
IMPURE = {"socket", "asyncio", "threading", "multiprocessing", "subprocess", "selectors", "zenoh", "time",
          "random", "logging", "signal", "datetime"}
BRAIN = {"tugswarm.core.field", "tugswarm.core.estimator", "tugswarm.core.node", "tugswarm.core.modes",
         "tugswarm.core.neighbours", "tugswarm.core.laws", "tugswarm.core.control", "tugswarm.codec",
         "tugswarm.transport"}
PURE = ["params", "rover_control", "autopilot", "autopilot_nav", "autopilot_guided", "ahrs", "telemetry", "streams",
        "vehicle", "vehicle_commands", "sim"]


def _imports(path: Path) -> list[str]:
    names = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
    return names


@pytest.mark.parametrize("module", PURE)
def test_module_does_no_io_and_knows_nothing_of_the_tug_brain(module: str) -> None:
    bad = [n for n in _imports(ROOT / "sitl" / f"{module}.py")
           if any(n == b or n.startswith(b + ".") for b in IMPURE | BRAIN)]
    assert bad == []


def test_the_impure_shell_is_where_the_sockets_are() -> None:
    assert "socket" in _imports(ROOT / "sitl" / "server.py")
