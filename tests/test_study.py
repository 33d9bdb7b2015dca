"""``tugswarm study``: the JSON schema, same trials for every law, determinism, errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tugswarm.config import load_config
from tugswarm.core.grasp import optimal_grasp
from tugswarm.core.laws import LAWS, PaperLaw
from tugswarm.study import _table, main

ROOT = Path(__file__).resolve().parents[1]
FIG6 = str(ROOT / "configs" / "fig6.toml")
FLEET6 = str(ROOT / "configs" / "scenarios" / "fleet6.toml")
SMALL = ["--trials", "6", "--seed", "3", "--horizon", "3", "--set", "kinematic.robots=5", "--json"]

REQUIRED = {"law", "trials", "capture_rate", "collisions", "min_pair_distance", "time_to_grasp_s", "q_ratio"}


def _rows(capsys: pytest.CaptureFixture[str], argv: list[str]) -> list[dict]:
    assert main(argv) == 0
    return [json.loads(line) for line in capsys.readouterr().out.splitlines() if line.strip()]


def test_json_schema(capsys: pytest.CaptureFixture[str]) -> None:
    (row,) = _rows(capsys, [FIG6, *SMALL])
    assert REQUIRED <= set(row)
    assert row["law"] == "paper" and row["trials"] == 6 and row["robots"] == 5
    assert 0.0 <= row["capture_rate"] <= 1.0
    assert isinstance(row["collisions"], int)
    assert {"median", "q10", "q90", "grasped", "never"} <= set(row["time_to_grasp_s"])
    assert row["time_to_grasp_s"]["grasped"] + row["time_to_grasp_s"]["never"] == 6
    assert {"mean", "min", "q10", "median"} <= set(row["q_ratio"])
    assert row["q_ratio"]["min"] <= row["q_ratio"]["median"] <= 1.0
    assert row["min_pair_distance"] > 0
    assert row["wall_time_s"] > 0
    assert row["free_robots"]["count"] == round((1 - row["capture_rate"]) * 30)
    assert 0.0 <= row["free_robots"]["projecting_on_a_vertex"] <= 1.0


def test_every_law_runs_on_the_same_trials(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(LAWS, "paper-slow", lambda: PaperLaw(speed_limit_mps=0.01, name="paper-slow"))
    fast, slow = _rows(capsys, [FIG6, *SMALL, "--laws", "paper,paper-slow"])
    assert (fast["law"], slow["law"]) == ("paper", "paper-slow")
    assert fast["trials"] == slow["trials"] and fast["seed"] == slow["seed"]
    assert fast["starts_digest"] == slow["starts_digest"]
    assert fast["q_optimum"] == slow["q_optimum"]
    assert slow["capture_rate"] <= fast["capture_rate"]


def test_same_seed_same_numbers(capsys: pytest.CaptureFixture[str]) -> None:
    (a,) = _rows(capsys, [FIG6, *SMALL])
    (b,) = _rows(capsys, [FIG6, *SMALL])
    for key in ("wall_time_s", "cpu_time_s"):
        a.pop(key), b.pop(key)
    assert a == b


def test_text_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([FIG6, *SMALL[:-1]]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].split()[:3] == ["law", "trials", "capture"]
    assert out.splitlines()[1].startswith("paper")


def test_text_table_has_time_ratio_and_q_ratio_and_fits_130_columns(capsys: pytest.CaptureFixture[str]) -> None:
    (row,) = _rows(capsys, [FIG6, *SMALL])
    lines = _table([row]).splitlines()
    assert all(len(line) <= 130 for line in lines)
    assert "t/bound" in lines[0] and "q/q*" in lines[0] and "median" in lines[0]
    assert "time_to_grasp_over_bound" not in row  # fig6 has no speed limit: the ratio is absent, shown as "-"
    fields = lines[1].split()
    assert fields[0] == "paper" and f"{row['q_ratio']['median']:.3f}" in fields
    timed = {**row, "time_to_grasp_over_bound": {"median": 2.345, "q10": 1.5, "q90": 3.25},
             "time_to_grasp_s": {"median": 40.0, "q10": 30.04, "q90": 61.0}}
    line = _table([timed]).splitlines()[1]
    assert "2.35 [1.50, 3.25]" in line and "40.0 [30.0, 61.0]" in line and len(line) <= 130


def test_disc_robots_use_the_offset_optimum_and_clearances(capsys: pytest.CaptureFixture[str]) -> None:
    """fleet6 (robot_radius 0.25): q* for centres on the offset curve; clearances are centre distance - 2 rho."""
    (row,) = _rows(capsys, [FLEET6, "--trials", "2", "--seed", "3", "--horizon", "2", "--set", "kinematic.robots=3",
                            "--laws", "capture", "--json"])
    cfg = load_config(FLEET6)
    assert row["q_optimum"] == optimal_grasp(cfg.hull, 3, cfg.field.dmin, robot_radius=0.25).q
    assert row["q_optimum"] > optimal_grasp(cfg.hull, 3, cfg.field.dmin).q
    assert row["min_pair_clearance"] == pytest.approx(row["min_pair_distance"] - 0.5)
    assert row["spacing_floor_m"] == pytest.approx(cfg.field.dmin - cfg.controller.spacing_tolerance_m)
    assert row["spacing_violations"] == 0
    assert row["time_to_grasp_over_bound"]["median"] is None  # nobody grasps in 2 s


def test_unknown_law_is_a_config_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([FIG6, *SMALL, "--laws", "nope"]) == 2
    assert "unknown law 'nope'" in capsys.readouterr().err


def test_check_phi_reports_monotonicity(capsys: pytest.CaptureFixture[str]) -> None:
    (row,) = _rows(capsys, [FIG6, *SMALL, "--check-phi"])
    assert 0 <= row["phi_monotone_trials"] <= 6
    assert row["phi_total_fall"]["min"] > 0
    assert row["phi_total_rise"]["min"] >= 0
