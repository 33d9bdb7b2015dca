"""The .tlog writer against pymavlink's own tlog reader and its ``mavlogdump.py`` tool."""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil
from record_support import autopilot_frames, daemon_frames

from tugswarm.record.tlog import TlogWriter, read_tlog, split_frames

EPOCH = 1_700_000_000.0  # a plausible UNIX start time [s]


def _write_mixed(path: Path) -> tuple[list[tuple[float, bytes]], int]:
    """Receive frames in awkward splits (several per chunk, split across chunks, garbage) plus sends."""
    rx = autopilot_frames(40)
    tx = daemon_frames(10)
    expected: list[tuple[float, bytes]] = []
    with TlogWriter(path, epoch_offset_s=EPOCH, flush_every=7) as w:
        # 1) a datagram holding three frames
        w.write_rx(1.0, rx[0] + rx[1] + rx[2])
        expected += [(1.0, rx[0]), (1.0, rx[1]), (1.0, rx[2])]
        # 2) a frame split across two reads: it completes (and is stamped) at the second read
        w.write_rx(1.5, rx[3][:5])
        w.write_rx(1.6, rx[3][5:] + rx[4])
        expected += [(1.6, rx[3]), (1.6, rx[4])]
        # 3) garbage between frames is not written
        w.write_rx(2.0, b"\x00\x11garbage" + rx[5])
        expected += [(2.0, rx[5])]
        # 4) interleaved sends and receives, one frame each
        for i in range(10):
            w.write_tx(3.0 + i * 0.1, tx[i])
            w.write_rx(3.05 + i * 0.1, rx[6 + i])
            expected += [(3.0 + i * 0.1, tx[i]), (3.05 + i * 0.1, rx[6 + i])]
        frames = w.frames
    return expected, frames


def test_entries_are_timestamp_then_frame(tmp_path: Path) -> None:
    path = tmp_path / "t.tlog"
    expected, frames = _write_mixed(path)
    assert frames == len(expected)
    data = path.read_bytes()
    # Decode the byte layout by hand: >Q microseconds then exactly the frame bytes.
    pos = 0
    for t, frame in expected:
        (usec,) = struct.unpack(">Q", data[pos : pos + 8])
        assert usec == round((t + EPOCH) * 1e6)
        assert data[pos + 8 : pos + 8 + len(frame)] == frame
        pos += 8 + len(frame)
    assert pos == len(data)
    assert [(round(u - EPOCH, 6), f) for u, f in read_tlog(path)] == [(round(t, 6), f) for t, f in expected]


def test_pymavlink_mavlogfile_reads_every_entry(tmp_path: Path) -> None:
    path = tmp_path / "t.tlog"
    expected, _ = _write_mixed(path)
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    got = []
    while (msg := log.recv_msg()) is not None:
        got.append((msg._timestamp, bytes(msg.get_msgbuf()), msg.get_type()))
    assert [g[1] for g in got] == [f for _, f in expected]
    for (ts, _, mtype), (t, _) in zip(got, expected, strict=True):
        assert ts == pytest.approx(t + EPOCH, abs=2e-6)
        assert mtype != "BAD_DATA"


def _mavlogdump() -> list[str]:
    script = shutil.which("mavlogdump.py") or str(Path(sys.executable).with_name("mavlogdump.py"))
    if not Path(script).exists():
        pytest.skip("mavlogdump.py (pymavlink) not installed")
    return [sys.executable, script]


@pytest.mark.integration
def test_mavlogdump_dumps_it(tmp_path: Path) -> None:
    path = tmp_path / "t.tlog"
    expected, _ = _write_mixed(path)
    env = {**os.environ, "MAVLINK20": "1"}
    out = subprocess.run([*_mavlogdump(), "--format", "json", "--show-source", str(path)],
                         capture_output=True, text=True, timeout=60, env=env, check=True)
    lines = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    assert len(lines) == len(expected)
    types = [line["meta"]["type"] for line in lines]
    assert "SET_POSITION_TARGET_GLOBAL_INT" in types and "GLOBAL_POSITION_INT" in types
    assert "BAD_DATA" not in types
    stamps = [line["meta"]["timestamp"] for line in lines]
    assert stamps == pytest.approx([t + EPOCH for t, _ in expected], abs=2e-6)
    # the daemon's frames are told apart by their source component (191), as in MAVProxy tlogs
    comps = {line["meta"]["type"]: line["meta"]["srcComponent"] for line in lines}
    assert comps["SET_POSITION_TARGET_GLOBAL_INT"] == 191 and comps["ATTITUDE"] == 1


def test_a_partial_last_entry_is_ignored_by_both_readers(tmp_path: Path) -> None:
    path = tmp_path / "t.tlog"
    expected, _ = _write_mixed(path)
    data = path.read_bytes()
    path.write_bytes(data[:-7])  # a writer killed mid-entry
    assert len(list(read_tlog(path))) == len(expected) - 1
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    n = 0
    while (msg := log.recv_msg()) is not None:
        n += msg.get_type() != "BAD_DATA"
    assert n == len(expected) - 1


def test_split_frames_and_counts_of_skipped_bytes(tmp_path: Path) -> None:
    frames = autopilot_frames(5)
    assert split_frames(b"".join(frames)) == frames
    with TlogWriter(tmp_path / "x.tlog") as w:
        w.write_rx(0.0, b"\xfd\x05not a frame at all, no")
        w.write_rx(0.1, frames[0])
    assert w.frames == 1
    assert w.skipped >= 1


def test_refuses_times_before_the_epoch_and_writes_after_close(tmp_path: Path) -> None:
    w = TlogWriter(tmp_path / "x.tlog", epoch_offset_s=0.0)
    with pytest.raises(ValueError, match="t:"):
        w.write_tx(-1.0, daemon_frames(1)[0])
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.write_tx(1.0, daemon_frames(1)[0])
