"""``tugswarm launch`` end to end: real processes on loopback (SITL, barge bridge, three tug daemons).

Each test launches ``configs/demo.toml`` from a temporary copy on free UDP (SITL) and TCP (zenoh)
port blocks, at ``--speed 2`` to stay well under two minutes on a shared two-core machine, and then
checks what a user relies on: the run reaches grasp (or is interrupted), every tug is left in HOLD
(the SITL's own record of each autopilot's mode, ``sitl/final.json``), no process the launcher
started is alive, every planned port binds again, and ``tugswarm replay`` of the run is identical.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.ports import free_block

from tugswarm.config import load_config
from tugswarm.fleet.plan import fleet_ports, plan
from tugswarm.fleet.rundir import read_json, read_statuses
from tugswarm.fleet.supervisor import busy_ports

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
SPEED = 2.0


def demo_copy(tmp_path: Path) -> Path:
    """configs/demo.toml with the SITL's and zenoh's port blocks moved to free ones."""
    text = (ROOT / "configs" / "demo.toml").read_text()
    udp = free_block(socket.SOCK_DGRAM, 4, 10)
    tcp = free_block(socket.SOCK_STREAM, 6, 1)
    text, k1 = re.subn(r"\[sitl\][^\[]*", f"[sitl]\nbase_port = {udp}\nport_stride = 10\n\n", text)
    text, k2 = re.subn(r"\[zenoh\][^\[]*", f'[zenoh]\ntopology = "peer"\nbase_port = {tcp}\n\n', text)
    assert k1 == k2 == 1
    path = tmp_path / "demo.toml"
    path.write_text(text)
    return path


def _launch(tmp_path: Path, *extra: str) -> tuple[subprocess.Popen[bytes], Path]:
    cfg = demo_copy(tmp_path)
    log = (tmp_path / "launch.log").open("wb")
    proc = subprocess.Popen([sys.executable, "-m", "tugswarm.cli", "launch", str(cfg), "--speed", f"{SPEED:g}",
                             "--runs-dir", str(tmp_path / "runs"), *extra],
                            stdout=log, stderr=subprocess.STDOUT, env=ENV, cwd=tmp_path)
    return proc, cfg


def _log(tmp_path: Path) -> str:
    return (tmp_path / "launch.log").read_text(errors="replace")


def _run_dir(tmp_path: Path) -> Path:
    (run,) = (tmp_path / "runs").iterdir()
    return run


def _check_clean(cfg_path: Path, run: Path) -> None:
    """No child alive, every planned port free, every autopilot in HOLD."""
    launch = read_json(run / "launch.json")
    assert launch["pids"], "the launch record lists the children"
    for pid in launch["pids"]:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    cfg = load_config(cfg_path)
    assert busy_ports(fleet_ports(cfg, plan(cfg, "c", "r"))) == []
    assert launch["ports_left_bound"] == [] and launch["killed"] == []
    final = read_json(run / "sitl" / "final.json")
    assert {i: m["mode"] for i, m in final["tugs"].items()} == dict.fromkeys(("tug1", "tug2", "tug3"), "HOLD")


def _wait_for(tmp_path: Path, proc: subprocess.Popen[bytes], pattern: str, timeout_s: float, count: int = 1) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if len(re.findall(pattern, _log(tmp_path))) >= count:
            return
        if proc.poll() is not None:
            pytest.fail(f"launch exited early ({proc.returncode}):\n{_log(tmp_path)[-4000:]}")
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    proc.wait(60)
    pytest.fail(f"no {pattern!r} within {timeout_s} s:\n{_log(tmp_path)[-4000:]}")


def test_a_three_tug_launch_reaches_grasp_and_leaves_nothing_behind(tmp_path: Path) -> None:
    # the demo's time to grasp varies with the seed and the input timing (30 to 120 s of sim time in
    # lock-step over seeds 1-4), hence the config's own 240 s: 2 minutes of wall time at --speed 2
    proc, cfg = _launch(tmp_path, "--timeout", "240")
    try:
        rc = proc.wait(330)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        proc.wait(60)
        pytest.fail(f"no end within 330 s:\n{_log(tmp_path)[-4000:]}")
    log = _log(tmp_path)
    assert rc == 0, log[-4000:]
    run = _run_dir(tmp_path)
    summary = read_json(run / "summary.json")
    assert summary["grasped"] and summary["outcome"] == "grasp"
    assert summary["attached"] == dict.fromkeys(("tug1", "tug2", "tug3"), True)
    assert summary["time_to_grasp_s"] is not None and summary["time_to_grasp_s"] > 0
    assert all(p is not None for p in summary["attach_points_m"].values())
    assert summary["all_hold"]
    # conservative time sync: the SITL waited for late daemons instead of letting their inputs go stale
    pacing = read_json(run / "sitl" / "pacing.json")
    assert pacing["max_lag_s"] == 0.3 and 0 < pacing["sim_per_wall"] <= SPEED * 1.05
    assert summary["run"]["pacing"]["stalls"] == pacing["stalls"]
    # No failsafe count asserted: a daemon starved of CPU for seconds (a loaded CI machine) rightly
    # faults on a lost link and recovers; the pacing record above is what shows the SITL waited.
    assert f"run directory: {run}" in log and "GRASP in" in log
    for name in ("config.toml", "launch.json", "statuses.jsonl", "sitl/truth.csv", "sitl/incidents.json",
                 "figures/trajectories.png", "figures/phi_q.png", "figures/separation.png", "barge/telemetry.tlog"):
        assert (run / name).exists(), name
    for tug in ("tug1", "tug2", "tug3"):
        assert (run / "tugs" / tug / "mission.mcap").stat().st_size > 0
        assert (run / "tugs" / tug / "telemetry.tlog").stat().st_size > 0
    _check_clean(cfg, run)


def test_ctrl_c_mid_run_holds_every_tug_stops_everything_and_replays_identically(tmp_path: Path) -> None:
    proc, cfg = _launch(tmp_path, "--timeout", "300")
    _wait_for(tmp_path, proc, r"START sent", 120)
    _wait_for(tmp_path, proc, r"tug\d:APPR.*tug\d:APPR", 60)  # moving, well before any grasp
    proc.send_signal(signal.SIGINT)  # what Ctrl-C delivers (the children are in sessions of their own)
    rc = proc.wait(90)
    log = _log(tmp_path)
    assert rc == 130, log[-4000:]
    run = _run_dir(tmp_path)
    launch = read_json(run / "launch.json")
    assert launch["reason"] == "interrupted" and launch["signal"] == "SIGINT"
    summary = read_json(run / "summary.json")
    assert summary["outcome"] == "interrupted" and summary["all_hold"]
    _check_clean(cfg, run)
    # the tugs' own statuses: every tug reported HOLD (or was attached) after the launcher's HOLD
    last = {s["tug"]: s["phase"] for s in read_statuses(run)}
    assert set(last) == {"tug1", "tug2", "tug3"} and all(p in ("HOLD", "ATTACHED") for p in last.values()), last
    replay = subprocess.run([sys.executable, "-m", "tugswarm.cli", "replay", str(run)], capture_output=True,
                            text=True, env=ENV, timeout=600)
    assert replay.returncode == 0, replay.stdout + replay.stderr
    assert replay.stdout.count(": identical: ") == 3, replay.stdout


def _pid_of(needle: str, config: Path) -> int | None:
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if str(config).encode() in argv and needle.encode() in argv:
            return int(entry.name)
    return None


def test_a_killed_daemon_is_reported_and_restarted_into_a_new_mission_log(tmp_path: Path) -> None:
    proc, cfg = _launch(tmp_path, "--timeout", "300")
    _wait_for(tmp_path, proc, r"START sent", 120)
    # killed only once its core has the START: a daemon killed before it would approach only once
    _wait_for(tmp_path, proc, r"tug tug2: [^\n]*WAITING -> APPROACH", 90)
    run = _run_dir(tmp_path)
    pid = _pid_of("tug2", run / "config.toml")
    assert pid is not None
    os.kill(pid, signal.SIGKILL)
    _wait_for(tmp_path, proc, r"tug2 killed by SIGKILL", 30)
    _wait_for(tmp_path, proc, r"tug2 restarted \(1/3\)", 10)
    # back on the fleet: the new daemon's core got the START the launcher repeats while a tug waits
    _wait_for(tmp_path, proc, r"tug tug2: [^\n]*WAITING -> APPROACH", 90, count=2)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(90) == 130, _log(tmp_path)[-4000:]
    launch = read_json(run / "launch.json")
    assert launch["restarts"] == {"tug2": 1}
    assert [e["kind"] for e in launch["events"] if e["name"] == "tug2"] == ["exited", "restarted"]
    assert (run / "tugs" / "tug2" / "mission-1.mcap").stat().st_size > 0
    _check_clean(cfg, run)
