"""``tugswarm study``: the JSON schema, same trials for every law, determinism, errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tugswarm.core.laws import LAWS, PaperLaw
from tugswarm.study import main

ROOT = Path(__file__).resolve().parents[1]
FIG6 = str(ROOT / "configs" / "fig6.toml")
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


def test_unknown_law_is_a_config_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([FIG6, *SMALL, "--laws", "nope"]) == 2
    assert "unknown law 'nope'" in capsys.readouterr().err


def test_check_phi_reports_monotonicity(capsys: pytest.CaptureFixture[str]) -> None:
    (row,) = _rows(capsys, [FIG6, *SMALL, "--check-phi"])
    assert 0 <= row["phi_monotone_trials"] <= 6
    assert row["phi_total_fall"]["min"] > 0
    assert row["phi_total_rise"]["min"] >= 0
