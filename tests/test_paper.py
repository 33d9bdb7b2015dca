"""``tugswarm paper``: the figure commands write their files and a complete summary."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tugswarm.paper import main

ROOT = Path(__file__).resolve().parents[1]

KEYS = {"robots", "attached", "converged", "time_to_grasp_s", "min_pair_distance", "final_min_spacing", "dmin",
        "phi_monotone", "phi_initial", "phi_final", "q_initial", "q_final", "collisions"}


@pytest.mark.parametrize(("figure", "robots", "dmin"), [("fig6", 20, 0.25), ("fig8", 10, 0.1)])
def test_paper_command_writes_figures_and_summary(tmp_path: Path, figure: str, robots: int, dmin: float,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / figure
    assert main([figure, "--out", str(out), "--horizon", "1.0",
                 "--config", str(ROOT / "configs" / f"{figure}.toml")]) == 0
    for name in ("trajectories.png", "metrics.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((out / "summary.json").read_text())
    assert KEYS <= set(data)
    assert data["robots"] == robots and data["dmin"] == dmin
    assert data["horizon_s"] == pytest.approx(1.0)
    assert data["phi_final"] < data["phi_initial"]
    assert data["collisions"] == 0
    printed = json.loads(capsys.readouterr().out.splitlines()[0])
    assert printed["robots"] == robots


def test_unknown_figure_is_rejected() -> None:
    with pytest.raises(SystemExit):
        main(["fig99"])
