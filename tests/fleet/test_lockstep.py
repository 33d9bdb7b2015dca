"""Lock-step mode: the whole fleet in one process, deterministic for a seed, replayable, reaches grasp."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tugswarm.config import apply_overrides, load_config
from tugswarm.fleet.lockstep import LinkModel, Lockstep, LockstepOptions
from tugswarm.fleet.rundir import read_json
from tugswarm.fleet.summary import build_summary
from tugswarm.record.mcapreader import read_mission_log
from tugswarm.record.records import CoreOut, MavlinkOut, ZenohOut
from tugswarm.replay import replay_log

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "configs" / "demo.toml"


def _run(run_dir: Path, cfg, **options) -> tuple[Lockstep, object]:  # noqa: ANN001
    run_dir.mkdir()
    engine = Lockstep(cfg, run_dir, LockstepOptions(**options))
    return engine, engine.run()


def _outputs(path: Path) -> list[object]:
    _, records = read_mission_log(path)
    return [r for r in records if isinstance(r, CoreOut | MavlinkOut | ZenohOut)]


def _launch_record(engine: Lockstep, outcome) -> dict:  # noqa: ANN001
    return {"reason": outcome.reason, "start_t_s": outcome.start_t_s, "final_t_s": outcome.final_t_s}


def test_two_runs_with_one_seed_are_identical_and_a_third_seed_differs(tmp_path: Path) -> None:
    # a lossy, late radio, so that the seeded transport draws matter too
    cfg = apply_overrides(load_config(DEMO), ["radio.loss=0.2", "radio.latency_s=0.15"])
    runs = []
    for name, c in (("a", cfg), ("b", cfg), ("c", apply_overrides(cfg, ["fleet.seed=7"]))):
        engine, outcome = _run(tmp_path / name, c, timeout_s=12.0, hold_s=1.0)
        from tugswarm.fleet.rundir import write_json, write_statuses

        write_statuses(engine.run_dir, engine.monitor.statuses)
        write_json(engine.run_dir / "launch.json", _launch_record(engine, outcome))
        runs.append((engine, outcome, build_summary(engine.run_dir, c)))
    (ea, oa, sa), (eb, ob, sb), (ec, _oc, sc) = runs
    assert oa == ob and oa.start_t_s is not None
    assert ea.lost == eb.lost > 0
    sa.pop("run"), sb.pop("run"), sc.pop("run")
    assert sa == sb
    for name in ("sitl/truth.csv", "sitl/incidents.json", "sitl/final.json", "statuses.jsonl"):
        assert (ea.run_dir / name).read_bytes() == (eb.run_dir / name).read_bytes(), name
    for tug in ("tug1", "tug2", "tug3"):
        a = _outputs(ea.run_dir / "tugs" / tug / "mission.mcap")
        b = _outputs(eb.run_dir / "tugs" / tug / "mission.mcap")
        assert len(a) > 100 and a == b, tug
    assert (ea.run_dir / "sitl/truth.csv").read_bytes() != (ec.run_dir / "sitl/truth.csv").read_bytes()


def test_lockstep_mission_logs_replay_identically(tmp_path: Path) -> None:
    cfg = load_config(DEMO)
    engine, _ = _run(tmp_path / "r", cfg, timeout_s=6.0, hold_s=0.5,
                     mavlink=LinkModel(latency_s=0.005, loss=0.01))
    for tug in ("tug1", "tug2", "tug3"):
        result = replay_log(engine.run_dir / "tugs" / tug / "mission.mcap")
        assert result.identical and result.corruption is None and result.outputs_compared > 50, result.verdict()


def test_no_recording_option_writes_no_mission_logs(tmp_path: Path) -> None:
    engine, outcome = _run(tmp_path / "r", load_config(DEMO), timeout_s=3.0, hold_s=0.2, record=False)
    assert not (engine.run_dir / "tugs").exists()
    assert (engine.run_dir / "sitl" / "truth.csv").exists() and outcome.reason == "timeout"


@pytest.mark.integration
def test_tugswarm_launch_lockstep_reaches_grasp_on_the_embedded_demo(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "tugswarm.cli", "launch", "--lockstep", "--no-status",
                           "--runs-dir", str(tmp_path)], capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (run,) = tmp_path.iterdir()
    summary = read_json(run / "summary.json")
    assert summary["grasped"] and summary["all_hold"] and summary["collisions"] == 0
    assert summary["run"]["mode"] == "lockstep"
    assert read_json(run / "launch.json")["reason"] == "grasp"
    assert "GRASP in" in proc.stdout and f"run directory: {run}" in proc.stdout
