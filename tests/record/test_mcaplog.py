"""The mission log: exact round trip, readable by the official MCAP reader, strict on damage."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.records import Chunk, Message
from record_support import autopilot_frames, daemon_frames

from tugswarm.record import (
    CoreError,
    CoreOut,
    CorruptLogError,
    LogHeader,
    LogOut,
    MavlinkIn,
    MavlinkOut,
    MissionLogReader,
    MissionLogWriter,
    ShellOut,
    TickIn,
    ZenohIn,
    ZenohOut,
    read_mission_log,
)
from tugswarm.record.canonical import canonical_json
from tugswarm.record.schemas import CHANNELS, SCHEMAS

HEADER = LogHeader(tug_id="tug01", config={"fleet": {"name": "f", "seed": 4}, "field": {"k": 0.1}}, seed=4,
                   git_describe="v0.1-3-gabc", epoch_offset_s=1.7e9, extra={"host": "test"})


def _records(n_steps: int) -> list:
    rx, tx = autopilot_frames(n_steps), daemon_frames(n_steps)
    out: list = []
    for i in range(n_steps):
        t = 10.0 + i * 0.05 + 1e-13 * i  # floats that only repr round-trips
        out.append(MavlinkIn(t, rx[i]))
        out.append(ZenohIn(t + 0.01, "tugswarm/f/tug/tug02/state", bytes([1, i % 256, 255, 0])))
        out.append(TickIn(t + 0.02))
        out.append(CoreOut(t + 0.02, canonical_json({"vel_east_mps": 0.1 + 0.2, "i": i, "neg0": -0.0})))
        out.append(MavlinkOut(t + 0.02, tx[i]))
        out.append(ZenohOut(t + 0.02, "tugswarm/f/tug/tug01/state", b"\x01" * (i % 7)))
        if i % 10 == 0:
            out.append(ZenohIn(t + 0.02, "tugswarm/f/alive/tug/tug03", b"", "delete"))
            out.append(LogOut(t + 0.02, "warning", f"step {i}: ünïcode"))
    out.append(CoreError(20.0, "ZeroDivisionError: float division by zero"))
    out.append(ShellOut(20.0, tx[0]))
    return out


def _write(path: Path, records: list, **kw) -> None:
    with MissionLogWriter(path, HEADER, **kw) as w:
        for r in records:
            w.write(r)


@pytest.fixture(scope="module")
def small_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    path = tmp_path_factory.mktemp("log") / "mission.mcap"
    records = _records(16)
    _write(path, records, chunk_size=500, flush_interval_s=0.2)
    return path, records


def test_round_trip_is_exact(small_log: tuple[Path, list]) -> None:
    path, records = small_log
    header, got = read_mission_log(path)
    assert header == HEADER
    assert got == records
    assert [r.t for r in got] == [r.t for r in records]  # == on floats: bit-exact apart from -0.0
    assert all(math.copysign(1, a.t) == math.copysign(1, b.t) for a, b in zip(got, records))
    assert '"neg0":-0.0' in got[3].canonical


@settings(derandomize=True, max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1e6, allow_nan=False), st.binary(max_size=300), st.text(max_size=30)),
                min_size=1, max_size=20))
def test_arbitrary_bytes_keys_and_times_round_trip(tmp_path_factory: pytest.TempPathFactory, items: list) -> None:
    path = tmp_path_factory.mktemp("h") / "m.mcap"
    records = []
    for t, data, key in items:
        records += [MavlinkIn(t, data), ZenohOut(t, key, data), LogOut(t, "info", key)]
    _write(path, records, chunk_size=256)
    assert read_mission_log(path)[1] == records


def test_the_official_mcap_reader_reads_it_with_schemas(small_log: tuple[Path, list]) -> None:
    path, records = small_log
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == len(records)
        assert {c.topic for c in summary.channels.values()} == set(CHANNELS)
        meta = list(reader.iter_metadata())
        assert [m.name for m in meta] == ["tugswarm"] and meta[0].metadata["tug_id"] == "tug01"
        messages = list(reader.iter_messages(log_time_order=False))
    assert len(messages) == len(records)
    for (schema, channel, message), record in zip(messages, records, strict=True):
        assert channel.topic == record.channel and channel.message_encoding == "json"
        assert schema.encoding == "jsonschema" and json.loads(schema.data) == SCHEMAS[schema.name]
        body = json.loads(message.data)
        assert set(SCHEMAS[schema.name]["required"]) <= set(body), channel.topic
        assert message.log_time == round(record.t * 1e9) and body["t"] == record.t


def _chunk_ends(path: Path) -> list[tuple[int, int]]:
    """(end offset, messages) of each chunk, found by the official stream reader."""
    ends, pos = [], 0
    data = path.read_bytes()
    with path.open("rb") as f:
        for record in StreamReader(f, emit_chunks=True).records:
            if isinstance(record, Chunk):
                start = data.index(record.data)  # unique: chunk payloads hold distinct sequences
                n = sum(isinstance(r, Message) for r in breakup_chunk(record))
                ends.append((start + len(record.data), n))
                pos = start
    assert pos
    return ends


def test_truncation_at_many_offsets_yields_the_intact_prefix(small_log: tuple[Path, list], tmp_path: Path) -> None:
    path, records = small_log
    data = path.read_bytes()
    ends = _chunk_ends(path)
    cut_path = tmp_path / "cut.mcap"
    offsets = sorted(set(range(0, len(data), 71)) | {len(data) - 1, len(data) - 8, 8, 9, 20})
    last = 0
    for cut in offsets:
        cut_path.write_bytes(data[:cut])
        got: list = []
        with pytest.raises(CorruptLogError) as err:
            reader = MissionLogReader(cut_path)
            for record in reader.records():
                got.append(record)
        assert str(cut_path) in str(err.value) and "byte offset" in str(err.value)
        assert 0 <= err.value.offset <= cut
        assert got == records[: len(got)], f"cut at {cut}: yielded a record that is not the original"
        # every chunk that ends before the cut is yielded: nothing intact is lost
        assert len(got) >= sum(n for end, n in ends if end <= cut), f"cut at {cut}"
        assert len(got) >= last
        last = len(got)
    assert last == len(records)  # a cut inside the summary still yields every record


def test_flipped_bytes_all_over_the_file_are_detected(small_log: tuple[Path, list], tmp_path: Path) -> None:
    # A stride of 53 bytes crosses every kind of field (lengths, CRCs, chunk headers, message bodies,
    # indexes, summary, footer); `bench`-style exhaustive runs over every byte are in docs/logs.md.
    path, records = small_log
    data = path.read_bytes()
    bad = tmp_path / "bad.mcap"
    for offset in sorted(set(range(0, len(data), 53)) | set(range(len(data) - 120, len(data)))):
        for mask in (0x01 << (offset % 8),):
            damaged = bytearray(data)
            damaged[offset] ^= mask
            bad.write_bytes(damaged)
            got: list = []
            with pytest.raises(CorruptLogError) as err:
                for record in MissionLogReader(bad).records():
                    got.append(record)
            assert got == records[: len(got)], f"flip at {offset}: a damaged record came out"
            assert str(bad) in str(err.value)
            assert err.value.offset <= len(data)


@settings(derandomize=True, max_examples=150, deadline=None)
@given(st.data())
def test_random_damage_never_yields_a_wrong_record(small_log: tuple[Path, list], tmp_path_factory, data) -> None:
    path, records = small_log
    raw = bytearray(path.read_bytes())
    for _ in range(data.draw(st.integers(1, 4))):
        raw[data.draw(st.integers(0, len(raw) - 1))] ^= data.draw(st.integers(1, 255))
    bad = tmp_path_factory.mktemp("d") / "bad.mcap"
    bad.write_bytes(bytes(raw))
    if bytes(raw) == path.read_bytes():  # two flips of the same bit cancel out
        return
    got: list = []
    with pytest.raises(CorruptLogError):
        for record in MissionLogReader(bad).records():
            got.append(record)
    assert got == records[: len(got)]


def test_header_damage_is_reported_at_construction(small_log: tuple[Path, list], tmp_path: Path) -> None:
    path, _ = small_log
    data = path.read_bytes()
    pos = data.index(b'"k":0.1')
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(data[:pos] + b'"k":0.3' + data[pos + 7 :])  # a tampered config, lengths intact
    with pytest.raises(CorruptLogError, match="CRC mismatch") as err:
        MissionLogReader(bad)
    assert err.value.offset > 0 and not err.value.truncated
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(CorruptLogError, match="bad magic"):
        MissionLogReader(bad)


def test_a_writer_that_never_closes_leaves_its_flushed_prefix(tmp_path: Path) -> None:
    path = tmp_path / "open.mcap"
    records = _records(100)
    w = MissionLogWriter(path, HEADER, chunk_size=1 << 20, flush_interval_s=0.5)
    for r in records:
        w.write(r)
        w.mark(r.t)
    # no close(): what reached the file is what the flushes (every 0.5 s of core time) wrote
    got: list = []
    with pytest.raises(CorruptLogError, match="without the MCAP footer") as err:
        for record in MissionLogReader(path).records():
            got.append(record)
    assert err.value.truncated
    assert got == records[: len(got)]
    assert got and got[-1].t >= records[-1].t - 0.6
    w.close()


_KILLED_WRITER = """
import sys
from tugswarm.record import LogHeader, MissionLogWriter, TickIn
w = MissionLogWriter(sys.argv[1], LogHeader(tug_id="k", config={}), flush_interval_s=0.1)
i = 0
while True:
    w.write(TickIn(i * 0.01))
    w.mark(i * 0.01)
    i += 1
    if i == 200:
        print("ready", flush=True)
"""


@pytest.mark.integration
def test_a_daemon_killed_mid_run_leaves_a_readable_prefix(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        time.sleep(0.2)
    finally:
        proc.kill()  # SIGKILL: no finally blocks, no footer
        proc.wait(timeout=10)
    got: list = []
    with pytest.raises(CorruptLogError) as err:
        for record in MissionLogReader(path).records():
            got.append(record)
    assert err.value.truncated
    assert len(got) >= 180  # everything up to the last flush (every 0.1 s of core time = 10 ticks)
    assert got == [TickIn(i * 0.01) for i in range(len(got))]


@pytest.mark.parametrize("t", [-0.5, math.nan, math.inf])
def test_negative_and_non_finite_times_are_refused_with_the_field_named(tmp_path: Path, t: float) -> None:
    with MissionLogWriter(tmp_path / "n.mcap", HEADER) as w, pytest.raises(ValueError, match="t:"):
        w.write(TickIn(t))
