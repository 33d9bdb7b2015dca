"""MissionRecorder: the run-directory layout, the tee into both logs, and the code fingerprint."""

from __future__ import annotations

from pathlib import Path

from record_support import autopilot_frames, daemon_frames

from tugswarm.record import (
    LogHeader,
    MavlinkIn,
    MissionRecorder,
    TickIn,
    code_fingerprint,
    read_mission_log,
    read_tlog,
    tug_log_paths,
)
from tugswarm.record.records import CoreError, MavlinkOut


class _Step:  # the two attributes of tugswarm.loop.Step the recorder reads
    def __init__(self, record, outputs):  # noqa: ANN001
        self.input, self.outputs = record, tuple(outputs)


def test_layout_tee_and_fingerprint(tmp_path: Path) -> None:
    assert tug_log_paths(tmp_path, "t1") == (tmp_path / "tugs/t1/mission.mcap", tmp_path / "tugs/t1/telemetry.tlog")
    assert tug_log_paths(tmp_path, "t1", 2)[0].name == "mission-2.mcap"
    rx, tx = autopilot_frames(3), daemon_frames(2)
    header = LogHeader(tug_id="t1", config={}, epoch_offset_s=1.7e9)
    with MissionRecorder.in_run_dir(tmp_path, header) as rec:
        rec.input(MavlinkIn(1.0, rx[0] + rx[1]))
        rec.outputs(_Step(MavlinkIn(1.0, b""), [MavlinkOut(1.0, tx[0])]))
        rec.input(TickIn(1.1))
        rec.error(TickIn(1.1), ZeroDivisionError("boom"))
        rec.shell_tx(1.2, tx[1])
    got_header, records = read_mission_log(tmp_path / "tugs/t1/mission.mcap")
    assert got_header.code_fingerprint == code_fingerprint() and len(got_header.code_fingerprint) == 16
    assert records[-2] == CoreError(1.1, "ZeroDivisionError: boom")
    assert [f for _, f in read_tlog(tmp_path / "tugs/t1/telemetry.tlog")] == [rx[0], rx[1], tx[0], tx[1]]


def test_the_fingerprint_sees_the_core_and_not_the_rest(tmp_path: Path) -> None:
    pkg = tmp_path / "tugswarm"
    (pkg / "core").mkdir(parents=True)
    (pkg / "core" / "node.py").write_text("x = 1\n")
    (pkg / "loop.py").write_text("y = 2\n")
    (pkg / "launch.py").write_text("z = 3\n")
    before = code_fingerprint(pkg)
    (pkg / "launch.py").write_text("z = 4\n")  # not on the pump's path
    assert code_fingerprint(pkg) == before
    (pkg / "core" / "node.py").write_text("x = 1.0\n")  # an uncommitted edit of the core
    assert code_fingerprint(pkg) != before
