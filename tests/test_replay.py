"""``tugswarm replay`` on missions flown by the real core against the SITL, recorded by the real recorder."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink import mavutil
from record_support import EPOCH_S, PAPER_LAW, demo_config, sitl_mission

from tugswarm.record import (
    CoreOut,
    MavlinkIn,
    MavlinkOut,
    MissionLogWriter,
    ShellOut,
    TickIn,
    ZenohIn,
    read_mission_log,
)
from tugswarm.record import code_fingerprint
from tugswarm.record.tlog import split_frames
from tugswarm.replay import EXIT_CORRUPT, EXIT_DIVERGED, EXIT_OK, EXIT_USAGE, find_logs, main, replay_log

TUGS = ["tug1", "tug2"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 s of the demo fleet (paper law) in SITL, two tugs with cores (started at 2 s), recorded as a daemon would."""
    root = tmp_path_factory.mktemp("run")
    sitl_mission(root, demo_config(*PAPER_LAW), 20.0, tug_ids=TUGS, start_at_s=2.0)
    return root


def _copy(run_dir: Path, dst: Path) -> Path:
    shutil.copytree(run_dir / "tugs", dst / "tugs")
    return dst


def _rewrite(src: Path, dst: Path, transform, header=None) -> None:  # noqa: ANN001
    h, records = read_mission_log(src)
    with MissionLogWriter(dst, header or h) as w:
        for r in transform(records):
            w.write(r)


def test_layout_and_a_replay_that_is_identical(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert find_logs(run_dir) == [run_dir / "tugs" / t / "mission.mcap" for t in TUGS]
    assert all((run_dir / "tugs" / t / "telemetry.tlog").stat().st_size > 0 for t in TUGS)
    assert main([str(run_dir)]) == EXIT_OK
    out = capsys.readouterr().out
    assert out.count(": identical:") == 2 and "DIVERGED" not in out
    result = replay_log(run_dir / "tugs" / "tug1" / "mission.mcap")
    header, records = read_mission_log(run_dir / "tugs" / "tug1" / "mission.mcap")
    assert result.identical and result.corruption is None and header.tug_id == "tug1"
    assert result.records == len(records)
    assert result.inputs == sum(isinstance(r, MavlinkIn | ZenohIn | TickIn) for r in records)
    assert result.outputs_compared == len(records) - result.inputs
    setpoints = [r for r in records if isinstance(r, CoreOut) and '"_type":"VelocitySetpoint"' in r.canonical]
    assert len(setpoints) > 100  # the mission really commanded (started at 2 s, 10 Hz)


def test_the_log_header_carries_config_seed_and_versions(run_dir: Path) -> None:
    from tugswarm.config import config_to_table

    header, _ = read_mission_log(run_dir / "tugs" / "tug2" / "mission.mcap")
    assert header.tug_id == "tug2" and header.seed == demo_config().fleet.seed
    assert header.config == json.loads(json.dumps(config_to_table(demo_config(*PAPER_LAW))))
    assert header.git_describe and header.epoch_offset_s == EPOCH_S


@pytest.mark.integration
def test_replay_in_another_process_with_another_hash_seed(run_dir: Path) -> None:
    # set/dict-order or hash dependence in the core would show up as a divergence here
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    proc = subprocess.run([sys.executable, "-m", "tugswarm.cli", "replay", str(run_dir), "--tug", "tug2"],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == EXIT_OK, proc.stdout + proc.stderr
    assert "tug2: identical" in proc.stdout and "tug1" not in proc.stdout


def test_a_changed_command_is_reported_with_time_and_input(run_dir: Path, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    src = run_dir / "tugs" / "tug1" / "mission.mcap"
    dst_dir = tmp_path / "tugs" / "tug1"
    dst_dir.mkdir(parents=True)
    _, records = read_mission_log(src)
    index = [i for i, r in enumerate(records) if isinstance(r, CoreOut) and "VelocitySetpoint" in r.canonical][40]
    target = records[index]
    cmd = json.loads(target.canonical)
    cmd["vel_east_mps"] = math.nextafter(cmd["vel_east_mps"], math.inf)  # one ulp

    def tamper(recs: list) -> list:
        from tugswarm.record.canonical import canonical_dumps

        return [replace(r, canonical=canonical_dumps(cmd)) if i == index else r for i, r in enumerate(recs)]

    _rewrite(src, dst_dir / "mission.mcap", tamper)
    assert main([str(tmp_path)]) == EXIT_DIVERGED
    out = capsys.readouterr().out
    assert "DIVERGED" in out and f"t={target.t!r}" in out
    preceding = next(r for r in reversed(records[:index]) if isinstance(r, MavlinkIn | ZenohIn | TickIn))
    assert isinstance(preceding, TickIn) and f"input:    tick t={preceding.t!r}" in out
    result = replay_log(dst_dir / "mission.mcap")
    assert result.divergence is not None and result.divergence.t == target.t
    assert result.divergence.logged.canonical != result.divergence.replayed.canonical


def test_a_missing_or_extra_output_and_a_changed_frame_diverge(run_dir: Path, tmp_path: Path) -> None:
    src = run_dir / "tugs" / "tug2" / "mission.mcap"
    _, records = read_mission_log(src)
    first_tx = next(i for i, r in enumerate(records) if isinstance(r, MavlinkOut))
    cases = {
        "dropped": lambda recs: recs[:first_tx] + recs[first_tx + 1 :],
        "extra": lambda recs: recs[: first_tx + 1] + [recs[first_tx]] + recs[first_tx + 1 :],
        "byte": lambda recs: [replace(r, data=r.data[:-1] + bytes([r.data[-1] ^ 1])) if i == first_tx else r
                              for i, r in enumerate(recs)],
    }
    for name, transform in cases.items():
        path = tmp_path / f"{name}.mcap"
        _rewrite(src, path, transform)
        result = replay_log(path)
        assert result.divergence is not None, name
        assert result.divergence.t == records[first_tx].t, name


def test_frames_the_shell_sent_itself_are_kept_but_not_compared(run_dir: Path, tmp_path: Path) -> None:
    from pymavlink.dialects.v20 import ardupilotmega as ml

    mav = ml.MAVLink(None, srcSystem=1, srcComponent=191)
    hold = bytes(mav.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(mav))
    src = run_dir / "tugs" / "tug1" / "mission.mcap"
    _rewrite(src, tmp_path / "m.mcap", lambda recs: [*recs, ShellOut(recs[-1].t, hold)])
    result = replay_log(tmp_path / "m.mcap")
    assert result.identical and result.shell_frames == 1
    assert read_mission_log(tmp_path / "m.mcap")[1][-1] == ShellOut(result.t_last, hold)


def test_replay_says_when_the_code_differs_from_the_logged_code(run_dir: Path, tmp_path: Path) -> None:
    src = run_dir / "tugs" / "tug1" / "mission.mcap"
    header, _ = read_mission_log(src)
    assert header.code_fingerprint  # filled in by the recorder
    if code_fingerprint() != header.code_fingerprint:
        pytest.skip("core/codec sources changed on disk during this test run (another session is editing them)")
    assert not any("code differs" in n for n in replay_log(src).notes)
    _rewrite(src, tmp_path / "m.mcap", lambda r: r, header=replace(header, code_fingerprint="0123456789abcdef"))
    result = replay_log(tmp_path / "m.mcap")
    assert result.identical and any("code differs" in n and "0123456789abcdef" in n for n in result.notes)


def test_replay_uses_the_logged_config(run_dir: Path, tmp_path: Path) -> None:
    src = run_dir / "tugs" / "tug1" / "mission.mcap"
    header, _ = read_mission_log(src)
    config = json.loads(json.dumps(header.config))
    config["field"]["k"] = config["field"]["k"] * 1.01
    _rewrite(src, tmp_path / "m.mcap", lambda r: r, header=replace(header, config=config))
    result = replay_log(tmp_path / "m.mcap")
    assert result.divergence is not None and "VelocitySetpoint" in result.divergence.logged.canonical


def test_a_truncated_log_replays_its_intact_part_and_exits_3(run_dir: Path, tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    dst = _copy(run_dir, tmp_path)
    log = dst / "tugs" / "tug1" / "mission.mcap"
    full = replay_log(log)
    data = log.read_bytes()
    for fraction in (0.37, 0.61, 0.93):
        log.write_bytes(data[: int(len(data) * fraction)])
        result = replay_log(log)
        assert result.identical and result.corruption is not None and result.corruption.truncated
        assert 0 < result.records < full.records and result.outputs_compared > 0
        assert main([str(dst), "--tug", "tug1"]) == EXIT_CORRUPT
        out = capsys.readouterr().out
        assert str(log) in out and "byte offset" in out and "identical as far as intact" in out


def test_a_flipped_byte_is_named_and_the_part_before_it_replays(run_dir: Path, tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    dst = _copy(run_dir, tmp_path)
    log = dst / "tugs" / "tug2" / "mission.mcap"
    data = bytearray(log.read_bytes())
    data[len(data) // 2] ^= 0x10
    log.write_bytes(bytes(data))
    assert main([str(dst)]) == EXIT_CORRUPT  # tug1 identical, tug2 damaged
    out = capsys.readouterr().out
    assert "tug1: identical:" in out and f"{log}: corrupt at byte offset" in out
    result = replay_log(log)
    assert result.identical and 0 < result.corruption.offset <= len(data) // 2 and result.records > 0


def test_usage_errors_exit_2(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(tmp_path)]) == EXIT_USAGE
    assert main([str(run_dir), "--tug", "nope"]) == EXIT_USAGE
    assert main([str(run_dir), "--set", "field.k"]) == EXIT_USAGE
    assert main([str(run_dir), "--set", "nosuch.k=1"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert "no mission logs" in err and "--set" in err


def test_what_if_with_the_logged_value_changes_nothing(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    k = demo_config().field.k
    assert main([str(run_dir), "--set", f"field.k={k!r}"]) == EXIT_OK
    stats = json.loads((run_dir / "whatif" / f"field.k={k!r}" / "whatif.json").read_text())["tugs"]
    assert [s["tug_id"] for s in stats] == TUGS
    for s in stats:
        assert s["paired"] > 100 and s["setpoints_logged"] == s["setpoints_whatif"]
        assert s["rms_dv_mps"] == 0.0 and s["max_dheading_deg"] == 0.0 and s["phase_differences"] == 0


def test_what_if_with_another_gain_shows_the_difference(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(run_dir), "--set", "field.k=0.3", "--tug", "tug1"]) == EXIT_OK
    out = capsys.readouterr().out
    assert "| tug1 |" in out and "tug2" not in out.split("written:")[0]
    where = run_dir / "whatif" / "field.k=0.3"
    (stats,) = json.loads((where / "whatif.json").read_text())["tugs"]
    assert stats["rms_dv_mps"] > 0.01 and stats["max_dv_mps"] >= stats["rms_dv_mps"]
    assert (where / "table.md").read_text().startswith("What-if (open loop) with field.k=0.3")
    assert (where / "setpoints.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _tlog_frames(path: Path) -> list[bytes]:
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    frames = []
    while (msg := log.recv_msg()) is not None:
        assert msg.get_type() != "BAD_DATA"
        frames.append(bytes(msg.get_msgbuf()))
    return frames


def test_the_tlog_holds_every_mavlink_frame_both_ways(run_dir: Path) -> None:
    for tug in TUGS:
        _, records = read_mission_log(run_dir / "tugs" / tug / "mission.mcap")
        expected = []
        for r in records:
            if isinstance(r, MavlinkIn | MavlinkOut):
                expected += split_frames(r.data)
        frames = _tlog_frames(run_dir / "tugs" / tug / "telemetry.tlog")
        assert frames == expected
        assert all(f[0] == 0xFD for f in frames)  # MAVLink 2; byte 6 is the source component
        assert any(f[6] == 191 for f in frames) and any(f[6] == 1 for f in frames)  # daemon and autopilot


def test_the_logged_law_options_rebuild_the_same_law(tmp_path: Path) -> None:
    """A mission flown with ``[controller.law_options]`` replays identically from its own header, and the
    options really reached the law: the same log replayed without them diverges."""
    from tugswarm.config import apply_overrides
    from tugswarm.fleet.lockstep import Lockstep, LockstepOptions

    cfg = apply_overrides(demo_config(), ["controller.law='capture'", "controller.law_options.speed_limit_mps=0.2",
                                          "controller.law_options.corner_steer=false"])
    (tmp_path / "r").mkdir()
    Lockstep(cfg, tmp_path / "r", LockstepOptions(timeout_s=5.0, hold_s=0.2)).run()
    src = tmp_path / "r" / "tugs" / "tug1" / "mission.mcap"
    header, _ = read_mission_log(src)
    logged = header.config["controller"]["law_options"]
    assert logged["speed_limit_mps"] == 0.2 and logged["corner_steer"] is False and logged == cfg.controller.law_options
    result = replay_log(src)
    assert result.identical and result.outputs_compared > 50, result.verdict()
    config = json.loads(json.dumps(header.config))
    del config["controller"]["law_options"]["speed_limit_mps"]  # back to the law's default (the tugs' vmax 0.3)
    _rewrite(src, tmp_path / "m.mcap", lambda r: r, header=replace(header, config=config))
    diverged = replay_log(tmp_path / "m.mcap")
    assert diverged.divergence is not None and "VelocitySetpoint" in diverged.divergence.logged.canonical
