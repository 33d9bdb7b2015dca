"""Run directory files: resolved config round trip, ground truth CSV, summary.json, status line, report, plot."""

from __future__ import annotations

import json
import math
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import make_config
from tugswarm.config import config_to_table, load_config
from tugswarm.core.messages import Health, Phase, SitlTruth, TruthTug, TugStatus
from tugswarm.fleet import rundir
from tugswarm.fleet.status import FleetMonitor
from tugswarm.fleet.summary import build_summary, summarise
from tugswarm.fleet.truth import Truth, TruthRecorder, read_truth

ROOT = Path(__file__).resolve().parents[2]


def test_run_dir_names_sort_by_time_and_never_collide(tmp_path: Path) -> None:
    t = datetime(2026, 12, 14, 19, 36, 5, tzinfo=timezone.utc)
    assert rundir.run_dir_name("demo", t) == "2026-12-14T19-36-05Z-demo"
    a, b = rundir.create_run_dir(tmp_path, "demo", t), rundir.create_run_dir(tmp_path, "demo", t)
    assert a.name == "2026-12-14T19-36-05Z-demo" and b.name == "2026-12-14T19-36-05Z-demo-2"


@pytest.mark.parametrize("name", ["demo", "fig1", "fleet50", "fig6-boats", "fig8-boats"])
def test_every_launchable_config_round_trips_through_the_run_dir_toml(tmp_path: Path, name: str) -> None:
    cfg = load_config(ROOT / "configs" / f"{name}.toml")
    path = rundir.write_config(tmp_path, cfg, header="resolved\nby a test")
    assert path.read_text().startswith("# resolved\n# by a test\n")
    assert config_to_table(load_config(path)) == config_to_table(cfg)


class _World:
    """Just enough of sitl.world.World for the recorder."""

    def __init__(self, n: int) -> None:
        self.step_count, self.dt, self.n = 0, 0.01, n
        self.incidents: list = []

    @property
    def t(self) -> float:
        return self.step_count * self.dt

    def tug_state(self):  # noqa: ANN201
        t = self.t
        pos = np.array([[3.0 - 0.1 * t, 0.5 * i] for i in range(self.n)])
        return type("S", (), {"position_m": pos, "yaw_rad": np.full(self.n, -0.0000001),
                              "attached": np.array([t >= 2.0 and i == 0 for i in range(self.n)])})()

    def barge_state(self):  # noqa: ANN201
        return type("B", (), {"position_m": np.array([0.0, 0.0]), "yaw_rad": 0.0})()

    @property
    def attach_points(self) -> np.ndarray:
        p = np.full((self.n, 2), np.nan)
        if self.t >= 2.0:
            p[0] = (1.0, 0.0)
        return p


def test_truth_recorder_writes_fixed_rate_rows_that_read_back(tmp_path: Path) -> None:
    world = _World(2)
    rec = TruthRecorder(tmp_path, ["a", "b"], world.dt)
    assert rec.due(0)
    rec.sample(world)  # the start (as the SITL node and the lock-step engine do)
    for _ in range(300):
        world.step_count += 1
        if rec.due(world.step_count):
            rec.sample(world)
    world.incidents = [type("I", (), {"t": 1.5, "kind": "tug_collision", "who": (0, 1), "severity": 0.01})()]
    ap = type("A", (), {"mode": Phase.HOLD, "armed": False})()
    rec.finish(world, [ap, ap])
    rec.finish(world, [ap, ap])  # idempotent
    truth = read_truth(tmp_path)
    assert truth.tug_ids == ("a", "b") and len(truth.t) == 31
    assert truth.t[0] == 0.0 and np.allclose(np.diff(truth.t), 0.1)
    assert truth.attached[:, 0].tolist() == [t >= 2.0 - 1e-9 for t in truth.t]
    assert np.isnan(truth.attach_points[0, 0, 0]) and truth.attach_points[-1, 0].tolist() == [1.0, 0.0]
    assert "-0.00000" not in (tmp_path / "sitl" / "truth.csv").read_text()  # no negative zeros
    inc = json.loads((tmp_path / "sitl" / "incidents.json").read_text())
    assert inc == [{"t": 1.5, "kind": "tug_collision", "tugs": ["a", "b"], "severity": 0.01}]
    assert json.loads((tmp_path / "sitl" / "final.json").read_text())["tugs"]["b"] == {"mode": "HOLD", "armed": False}
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y\n1,2\n")
    with pytest.raises(ValueError, match="not a ground-truth CSV"):
        read_truth(bad)


def _truth(ids: tuple[str, ...], t: np.ndarray, xy: np.ndarray, attached: np.ndarray, points: np.ndarray) -> Truth:
    k = len(t)
    return Truth(ids, t, np.zeros((k, 3)), xy, np.zeros((k, len(ids))), attached, points)


def test_summary_grasp_time_separation_quality_failsafes_and_counters() -> None:
    cfg = make_config()
    ids = ("tug1", "tug2", "tug3")
    t = np.arange(0.0, 10.0, 0.1)
    xy = np.zeros((len(t), 3, 2))
    xy[:, 0] = (0.0, 1.0)
    xy[:, 1] = (-1.5, 0.0)
    xy[:, 2] = np.stack([1.5 + 0 * t, 2.0 - 0.1 * t], axis=1)  # closest to tug1 at the end
    att = np.zeros((len(t), 3), dtype=bool)
    att[t >= 3.0 - 1e-9, 0] = True
    att[t >= 5.0 - 1e-9, 1] = True
    att[t >= 7.0 - 1e-9, 2] = True
    pts = np.full((len(t), 3, 2), np.nan)
    pts[-1] = [(0.0, 0.35), (-1.0, 0.0), (1.0, -0.35)]
    statuses = [
        {"tug": "tug1", "phase": "APPROACH", "dropped": 0, "rejected": 0, "stale": 0},
        {"tug": "tug1", "phase": "FAULT", "dropped": 1, "rejected": 2, "stale": 0},
        {"tug": "tug1", "phase": "FAULT", "dropped": 1, "rejected": 2, "stale": 0},
        {"tug": "tug1", "phase": "APPROACH", "dropped": 1, "rejected": 3, "stale": 1},
        {"tug": "tug2", "phase": "FAULT", "dropped": 5, "rejected": 0, "stale": 0},
    ]
    final = {"t": 10.0, "tugs": {i: {"mode": "HOLD", "armed": True} for i in ids}}
    incidents = [{"t": 1.0, "kind": "barge_impact", "tugs": ["tug2"], "severity": 0.2}]
    s = summarise(cfg, _truth(ids, t, xy, att, pts), incidents, final, statuses,
                  {"start_t_s": 1.0, "reason": "grasp", "mode": "lockstep", "config": "x"})
    assert s["grasped"] and s["outcome"] == "grasp"
    assert s["grasp_t_s"] == pytest.approx(7.0) and s["time_to_grasp_s"] == pytest.approx(6.0)
    assert s["attach_t_s"] == {"tug1": 3.0, "tug2": 5.0, "tug3": 7.0}
    assert s["attach_points_m"]["tug2"] == [-1.0, 0.0]
    d = min(math.hypot(1.5, 1.0 - (2.0 - 0.1 * 9.9)), 1.5 * 2)  # tug3 passes tug1
    assert s["min_separation_m"] == pytest.approx(min(d, math.hypot(1.5, 1.0)) - 0.5, abs=1e-3)
    assert s["q_final"] == pytest.approx(0.35 + 1.0 + math.hypot(1.0, 0.35), abs=1e-4)
    assert 0 < s["q_ratio"] <= 1.0 + 1e-9
    assert s["failsafes"] == 2 and s["failsafes_by_tug"] == {"tug1": 1, "tug2": 1, "tug3": 0}
    assert (s["dropped"], s["rejected"], s["stale"]) == (6, 3, 1)
    assert s["collisions"] == 0 and s["incidents"] == {"barge_impact": 1}
    assert s["all_hold"] and s["run"] == {"mode": "lockstep"}
    json.dumps(s)  # JSON-able
    # a launch that ended (timeout) at t = 6 s: tug3's docking at 7 s, during the final HOLD, does not count
    late = summarise(cfg, _truth(ids, t, xy, att, pts), incidents, final, statuses,
                     {"start_t_s": 1.0, "end_t_s": 6.0, "reason": "timeout"})
    assert not late["grasped"] and late["time_to_grasp_s"] is None
    assert late["attached"] == {"tug1": True, "tug2": True, "tug3": False} and late["attach_points_m"]["tug3"] is None


def test_summary_without_grasp_and_without_a_sitl() -> None:
    cfg = make_config()
    none = summarise(cfg, None, [], None, [{"tug": "tug1", "phase": "ATTACHED", "dropped": 0, "rejected": 0, "stale": 0}],
                     {"reason": "timeout"})
    assert not none["grasped"] and none["time_to_grasp_s"] is None and none["min_separation_m"] is None
    assert none["attached"] == {"tug1": True, "tug2": False, "tug3": False} and not none["all_hold"]


def _status(tug: str, phase: Phase, t: float, reason: str = "", health: Health = Health(0)) -> TugStatus:
    return TugStatus(tug_id=tug, seq=1, t=t, phase=phase, health=health, reason=reason, dropped=0, rejected=0,
                     stale=0, version="x")


def test_monitor_line_counts_phases_phi_q_separation_and_warnings() -> None:
    cfg = make_config()
    mon = FleetMonitor(cfg)
    assert not mon.all_in(Phase.WAITING) and "tug1:?" in mon.line(0.0)
    for i in ("tug1", "tug2", "tug3"):
        mon.on_message(_status(i, Phase.WAITING, 1.0), 1.0)
    assert mon.all_in(Phase.WAITING)
    truth = SitlTruth(seq=1, t=12.5, barge_x_m=0.0, barge_y_m=0.0, barge_yaw_rad=0.0, barge_vx_mps=0.0,
                      barge_vy_mps=0.0, barge_yaw_rate_radps=0.0, incidents=1, tugs=(
                          TruthTug(tug_id="tug1", x_m=0.0, y_m=0.6, yaw_rad=0.0, vx_mps=0.0, vy_mps=0.0, attached=True),
                          TruthTug(tug_id="tug2", x_m=-2.0, y_m=0.0, yaw_rad=0.0, vx_mps=0.0, vy_mps=0.0, attached=False),
                          TruthTug(tug_id="tug3", x_m=0.8, y_m=0.6, yaw_rad=0.0, vx_mps=0.0, vy_mps=0.0, attached=False)))
    mon.on_message(truth, 12.5)
    mon.on_message(_status("tug2", Phase.FAULT, 12.0, "barge pose stale", Health.BARGE_STALE), 12.5)
    line = mon.line(12.5)
    assert line.startswith("t=   12.5 s  attached 1/3")
    assert "sep_min=0.30 m" in line and "q=0.35" in line and "tug2:FAULT" in line
    assert "tug2 FAULT: barge pose stale" in line and "1 SITL incident(s)" in line
    assert "tug1 silent" in mon.line(20.0)
    assert not mon.grasped()
    assert mon.min_separation_seen_m == pytest.approx(0.3)
    assert [s["phase"] for s in mon.statuses if s["tug"] == "tug2"] == ["WAITING", "FAULT"]


def test_report_and_plot_commands_on_a_tiny_run_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tugswarm import report, runplots

    cfg = make_config()
    rundir.write_config(tmp_path, cfg)
    world = _World(3)
    rec = TruthRecorder(tmp_path, ["tug1", "tug2", "tug3"], world.dt)
    for _ in range(100):
        world.step_count += 1
        if rec.due(world.step_count):
            rec.sample(world)
    rec.finish(world, [])
    rundir.write_json(tmp_path / "launch.json", {"reason": "timeout", "start_t_s": 0.5, "mode": "live", "speed": 2.0})
    assert report.main([str(tmp_path)]) == 0  # no summary.json yet: computed and written
    out = capsys.readouterr().out
    assert "TIMEOUT: attached 0/3" in out and f"run directory: {tmp_path}" in out
    assert build_summary(tmp_path) == rundir.read_json(tmp_path / "summary.json")
    assert report.main([str(tmp_path), "--json"]) == 0 and '"grasped": false' in capsys.readouterr().out
    assert runplots.main([str(tmp_path)]) == 0
    assert all((tmp_path / "figures" / f).stat().st_size > 1000 for f in runplots.FIGURES)
    assert report.main([str(tmp_path / "nope")]) == 2


def test_monitor_without_a_sitl_uses_the_tugs_states_and_the_barge_pose() -> None:
    from tests.helpers import neighbour_state
    from tugswarm.core.messages import BargePose

    mon = FleetMonitor(make_config(sitl__enabled=False))
    for i, (x, y) in zip(("tug1", "tug2", "tug3"), ((0.0, 0.6), (-2.0, 0.0), (0.8, 0.6))):
        mon.on_message(neighbour_state(5.0, 1, i, x, y), 5.0)
    assert "sep_min=-" in mon.line(5.0)  # no barge pose yet
    mon.on_message(BargePose(seq=1, t=5.0, x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=0.0, vy_mps=0.0, yaw_rate_radps=0.0,
                             cov_xx_m2=1e-4, cov_xy_m2=0.0, cov_yy_m2=1e-4, var_yaw_rad2=1e-4), 5.0)
    mon.on_message(_status("tug1", Phase.ATTACHED, 5.0), 5.0)
    line = mon.line(5.0)
    assert "attached 1/3" in line and "sep_min=0.30 m" in line and "q=0.35" in line
