"""A tug's mission log: every input its core received and every output it produced, in MCAP.

MCAP is the container Foxglove opens natively (and the ``mcap`` CLI, and ROS 2 tooling). One file
per daemon run (layout and channels: ``docs/logs.md``; schemas: `tugswarm.record.schemas`):

- MCAP ``Header`` (library ``tugswarm <version>``), then one ``Metadata`` record named ``tugswarm``
  holding the `LogHeader` (tug id, seed, resolved config as JSON, versions, epoch offset) and a
  CRC-32 of those values (MCAP metadata has no CRC of its own, and a flipped byte in the config would
  otherwise replay a different mission).
- Then messages in exactly the order `tugswarm.loop.pump` produced them: an inbound record, then what
  it caused. ``log_time`` = ``publish_time`` = the core time ``t`` in integer nanoseconds (what
  Foxglove plots against); the exact float ``t`` is in the JSON. ``sequence`` counts every message of
  the file from 0, so a lost chunk cannot go unnoticed.

Crash safety (`MissionLogWriter`): small chunks (``chunk_size``, default 32 KiB) and, at the end of
a pump step (`MissionLogWriter.mark`), a flush of the open chunk to the operating system every
``flush_interval_s`` of core time, so a daemon killed mid-run leaves a file whose prefix up to the
last flush reads back. Chunks carry a CRC of their
content, the data section a CRC of itself (``enable_data_crcs``), the summary a CRC in the footer.

Reading (`MissionLogReader`) does not trust the summary: it walks the records from the start, checks
every CRC, length and sequence number, and yields records chunk by chunk, only after a chunk has
checked out. The first problem raises `CorruptLogError` naming the file, the byte offset and what is
wrong, after everything intact before it has been yielded (replay replays what is intact).

Impure (files).
"""

from __future__ import annotations

import base64
import json
import math
import struct
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Header, Metadata, Schema
from mcap.writer import CompressionType, Writer

from tugswarm import __version__
from tugswarm.record.canonical import canonical_dumps
from tugswarm.record.records import (
    CoreError,
    CoreOut,
    LogOut,
    LogRecord,
    MavlinkIn,
    MavlinkOut,
    TickIn,
    ZenohIn,
    ZenohOut,
)
from tugswarm.record.schemas import CHANNELS, LOG_LEVELS, schema_bytes

__all__ = ["LogHeader", "MissionLogWriter", "MissionLogReader", "CorruptLogError", "read_mission_log", "FORMAT"]

FORMAT = "tugswarm-mission-log"
FORMAT_VERSION = 1
METADATA_NAME = "tugswarm"
_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_OP_MESSAGE_INDEX, _OP_ATTACHMENT, _OP_METADATA, _OP_DATA_END = 0x07, 0x09, 0x0C, 0x0F
_SUMMARY_OPS = {0x03, 0x04, 0x08, 0x0A, 0x0B, 0x0D, 0x0E}  # records allowed between DataEnd and Footer
_U64 = struct.Struct("<Q")
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # MCAP Message: channel_id, sequence, log_time, publish_time
_LEVEL_NAMES = {v: k for k, v in LOG_LEVELS.items()}
# What parsing damaged bytes can raise (UnicodeDecodeError and JSONDecodeError are ValueErrors).
_PARSE_ERRORS = (McapError, ValueError, KeyError, TypeError, IndexError, OverflowError, struct.error)


class CorruptLogError(Exception):
    """A mission log that is truncated or damaged at ``offset``; the records before it were intact.

    Attributes:
        path: the file.
        offset: byte offset of the first record that could not be trusted.
        reason: what is wrong.
        truncated: True when the file simply ends early (a killed writer), False for damage.
    """

    def __init__(self, path: str | Path, offset: int, reason: str, *, truncated: bool = False) -> None:
        self.path = str(path)
        self.offset = offset
        self.reason = reason
        self.truncated = truncated
        kind = "truncated" if truncated else "corrupt"
        super().__init__(f"{self.path}: {kind} at byte offset {offset}: {reason}")


@dataclass(frozen=True, slots=True)
class LogHeader:
    """What a replay needs besides the records: which tug, which config, which software."""

    tug_id: str
    config: Mapping[str, Any]
    """The resolved configuration (`tugswarm.config.config_to_table`)."""
    seed: int = 0
    tugswarm_version: str = __version__
    git_describe: str = ""
    """``git describe --always --dirty`` of the running tree, passed in by the shell ("" if unknown)."""
    epoch_offset_s: float = 0.0
    """UNIX time minus core time [s] at the start of the run (to place ``t`` on a calendar)."""
    extra: Mapping[str, str] = field(default_factory=dict)
    """Free-form strings the shell adds (host, start time, restart count...)."""

    def to_metadata(self) -> dict[str, str]:
        values = {
            "format": FORMAT,
            "format_version": str(FORMAT_VERSION),
            "tug_id": self.tug_id,
            "seed": str(self.seed),
            "tugswarm_version": self.tugswarm_version,
            "git_describe": self.git_describe,
            "epoch_offset_s": repr(float(self.epoch_offset_s)),
            "config": canonical_dumps(self.config),
            "extra": canonical_dumps(dict(self.extra)),
        }
        values["crc32"] = str(zlib.crc32(canonical_dumps(values).encode()))
        return values

    @staticmethod
    def from_metadata(values: Mapping[str, str]) -> LogHeader:
        """Raises: ValueError naming the key that is missing or wrong."""
        body = {k: v for k, v in values.items() if k != "crc32"}
        if values.get("crc32") != str(zlib.crc32(canonical_dumps(body).encode())):
            raise ValueError("header metadata: CRC mismatch (a value was altered)")
        if body.get("format") != FORMAT:
            raise ValueError(f"header metadata: format is {body.get('format')!r}, not {FORMAT!r}")
        if body.get("format_version") != str(FORMAT_VERSION):
            raise ValueError(f"header metadata: format_version {body.get('format_version')!r} is not {FORMAT_VERSION}")
        return LogHeader(
            tug_id=body["tug_id"],
            config=json.loads(body["config"]),
            seed=int(body["seed"]),
            tugswarm_version=body["tugswarm_version"],
            git_describe=body["git_describe"],
            epoch_offset_s=float(body["epoch_offset_s"]),
            extra=json.loads(body["extra"]),
        )


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def _encode(record: LogRecord, tug_id: str) -> bytes:
    t = float(record.t)
    # The hot channels are spliced as text (3x faster than json.dumps; a finite float's repr is
    # exactly what json writes, and _ns() has already refused non-finite times).
    if isinstance(record, MavlinkIn | MavlinkOut):
        return f'{{"t":{t!r},"data":"{_b64(record.data)}"}}'.encode()
    if isinstance(record, TickIn):
        return f'{{"t":{t!r}}}'.encode()
    if isinstance(record, CoreOut):  # so the stored command is byte-for-byte its canonical form
        return f'{{"out":{record.canonical},"t":{t!r}}}'.encode()
    if isinstance(record, ZenohIn | ZenohOut):
        kind = record.kind if isinstance(record, ZenohIn) else "put"
        return f'{{"t":{t!r},"key":{json.dumps(record.key)},"data":"{_b64(record.data)}","kind":"{kind}"}}'.encode()
    if isinstance(record, LogOut):
        ns = _ns(t)
        body = {
            "timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
            "level": LOG_LEVELS.get(record.level, 0), "message": record.text, "name": tug_id,
            "file": "", "line": 0, "t": t,
        }
    elif isinstance(record, CoreError):
        body = {"t": t, "error": record.error}
    else:
        raise TypeError(f"record: not a mission-log record: {record!r}")
    return json.dumps(body, separators=(",", ":"), allow_nan=False, ensure_ascii=False).encode()


def _ns(t: float) -> int:
    if not (isinstance(t, int | float) and math.isfinite(t)):
        raise ValueError(f"t: must be a finite time in seconds, got {t!r}")
    ns = round(t * 1e9)
    if not 0 <= ns < 2**64:
        raise ValueError(f"t: must be a non-negative time in seconds, got {t!r}")
    return ns


def _decode(topic: str, data: bytes) -> LogRecord:
    body = json.loads(data)
    t = float(body["t"])
    if topic == "mavlink/rx":
        return MavlinkIn(t, base64.b64decode(body["data"], validate=True))
    if topic == "mavlink/tx":
        return MavlinkOut(t, base64.b64decode(body["data"], validate=True))
    if topic == "zenoh/rx":
        return ZenohIn(t, body["key"], base64.b64decode(body["data"], validate=True), body["kind"])
    if topic == "zenoh/tx":
        return ZenohOut(t, body["key"], base64.b64decode(body["data"], validate=True))
    if topic == "tick":
        return TickIn(t)
    if topic == "core/out":
        return CoreOut(t, canonical_dumps(body["out"]))
    if topic == "log":
        return LogOut(t, _LEVEL_NAMES.get(body["level"], "unknown"), body["message"])
    if topic == "core/error":
        return CoreError(t, body["error"])
    raise ValueError(f"unknown channel topic {topic!r}")


class MissionLogWriter:
    """Writes one tug's mission log.

    Args:
        path: the ``.mcap`` file to create (truncated if it exists).
        header: what goes into the ``tugswarm`` metadata record.
        chunk_size: a chunk is closed once it holds this many bytes.
        flush_interval_s: at a `mark`, close the open chunk and flush the file if this much core
            time [s] has passed since the last flush.

    Raises:
        ValueError: a record with a negative time (MCAP times are unsigned).
    """

    def __init__(self, path: str | Path, header: LogHeader, *, chunk_size: int = 32 * 1024,
                 flush_interval_s: float = 1.0) -> None:
        self.path = Path(path)
        self.header = header
        self.flush_interval_s = flush_interval_s
        self.records_written = 0
        self._file = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.NONE,
                              enable_crcs=True, enable_data_crcs=True)
        self._writer.start(profile="", library=f"tugswarm {__version__}; mcap-python")
        self._writer.add_metadata(METADATA_NAME, header.to_metadata())
        self._channels: dict[str, int] = {}
        schema_ids: dict[str, int] = {}
        for topic, schema in CHANNELS.items():
            if schema not in schema_ids:
                schema_ids[schema] = self._writer.register_schema(schema, "jsonschema", schema_bytes(schema))
            self._channels[topic] = self._writer.register_channel(topic, "json", schema_ids[schema])
        self._file.flush()
        self._last_flush_t: float | None = None
        self._closed = False

    def write(self, record: LogRecord) -> None:
        """Append one record (in the order the pump produced it)."""
        if self._closed:
            raise ValueError(f"{self.path}: the mission log writer is closed")
        ns = _ns(record.t)
        self._writer.add_message(self._channels[record.channel], ns, _encode(record, self.header.tug_id), ns,
                                 self.records_written % 2**32)
        self.records_written += 1

    def mark(self, t: float) -> None:
        """A consistent point (the end of a pump step) at core time ``t``: flush if one is due.

        Flushing only here means a killed daemon's log usually ends between steps, not inside one.
        """
        if self._last_flush_t is None:
            self._last_flush_t = t
        elif t - self._last_flush_t >= self.flush_interval_s:
            self.flush()
            self._last_flush_t = t

    def flush(self) -> None:
        """Close the open chunk and hand the file's bytes to the operating system (no fsync)."""
        if not self._closed:
            self._writer.flush()

    def close(self) -> None:
        """Write the summary and footer and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._writer.finish()
        self._file.close()

    def __enter__(self) -> MissionLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _parse(cls: Any, body: bytes, *args: Any) -> Any:
    stream = ReadDataStream(BytesIO(body))
    record = cls.read(stream, *args)
    if stream.count != len(body):
        raise ValueError(f"{cls.__name__} record: {len(body)} bytes, its fields use {stream.count}")
    return record


def _frames(data: bytes | memoryview, start: int, end: int) -> Iterator[tuple[int, int, bytes]]:
    """(offset, opcode, body) of each record in data[start:end]; ValueError on a bad length."""
    pos = start
    while pos < end:
        if pos + 9 > end:
            raise ValueError(f"record header at byte {pos} runs past the end")
        op = data[pos]
        (length,) = _U64.unpack_from(data, pos + 1)
        if pos + 9 + length > end:
            raise ValueError(f"record at byte {pos} claims {length} bytes, {end - pos - 9} remain")
        yield pos, op, bytes(data[pos + 9 : pos + 9 + length])
        pos += 9 + length


class MissionLogReader:
    """Reads a mission log strictly, in file order.

    Args:
        path: the ``.mcap`` file.

    Attributes:
        header: the `LogHeader` (read at construction).
        records_read: records yielded so far.
        complete: True once the whole file, footer included, has been read and checked.

    Raises:
        CorruptLogError: at construction if the header cannot be read; from `records` at the first
            damaged or missing byte, after every intact record before it.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._data = self.path.read_bytes()
        except OSError as err:
            raise CorruptLogError(self.path, 0, f"cannot read: {err.strerror or err}") from None
        self.records_read = 0
        self.complete = False
        self._pos = self._read_preamble()

    def _fail(self, offset: int, reason: str, truncated: bool = False) -> CorruptLogError:
        return CorruptLogError(self.path, offset, reason, truncated=truncated)

    def _read_preamble(self) -> int:
        data = self._data
        if len(data) < len(_MAGIC) and _MAGIC.startswith(data):
            raise self._fail(len(data), "the file ends inside the MCAP magic", truncated=True)
        if not data.startswith(_MAGIC):
            raise self._fail(0, "not an MCAP file (bad magic)")
        found: list[tuple[int, int, bytes]] = []
        try:
            for frame in _frames(data, len(_MAGIC), len(data)):
                found.append(frame)
                if len(found) == 2:
                    break
        except ValueError as err:
            raise self._fail(found[-1][0] + 9 + len(found[-1][2]) if found else len(_MAGIC),
                             f"the file ends before the tugswarm header ({err})", truncated=True) from None
        if len(found) < 2:
            raise self._fail(len(data), "the file ends before the tugswarm header", truncated=True)
        (h_pos, h_op, h_body), (m_pos, m_op, m_body) = found
        if h_op != _OP_HEADER:
            raise self._fail(h_pos, f"first record has opcode 0x{h_op:02x}, not an MCAP Header")
        try:
            _parse(Header, h_body)
        except _PARSE_ERRORS as err:
            raise self._fail(h_pos, f"unreadable MCAP Header ({err})") from None
        try:
            if m_op != _OP_METADATA:
                raise ValueError(f"opcode 0x{m_op:02x}, not Metadata")
            meta = _parse(Metadata, m_body)
            if meta.name != METADATA_NAME:
                raise ValueError(f"metadata record {meta.name!r}, not {METADATA_NAME!r}")
            self.header = LogHeader.from_metadata(meta.metadata)
        except _PARSE_ERRORS as err:
            raise self._fail(m_pos, f"no valid tugswarm header record ({err})") from None
        return m_pos + 9 + len(m_body)

    def records(self) -> Iterator[LogRecord]:
        """Yield every record in file order; raise `CorruptLogError` at the first damage (see class)."""
        data, end = self._data, len(self._data)
        schemas: dict[int, Schema] = {}
        channels: dict[int, str] = {}
        expected_seq = 0
        pos = self._pos
        while True:
            if pos == end:
                raise self._fail(pos, "the file ends without the MCAP footer (the writer did not finish: "
                                      "killed, or still running)", truncated=True)
            if pos + 9 > end:
                raise self._fail(pos, f"the file ends inside a record header ({end - pos} of 9 bytes)", truncated=True)
            op = data[pos]
            (length,) = _U64.unpack_from(data, pos + 1)
            if pos + 9 + length > end:
                raise self._fail(pos, f"a record (opcode 0x{op:02x}) claims {length} bytes, {end - pos - 9} remain",
                                 truncated=length < 2**32)
            body = data[pos + 9 : pos + 9 + length]
            if op == _OP_DATA_END:
                self._check_tail(pos, body)
                self.complete = True
                return
            try:
                batch = self._top_record(op, body, schemas, channels)
                for rec_seq, _ in batch:
                    if rec_seq != expected_seq % 2**32:
                        raise ValueError(f"message sequence {rec_seq} where {expected_seq} was expected "
                                         "(records are missing)")
                    expected_seq += 1
            except _PARSE_ERRORS as err:
                raise self._fail(pos, f"{_OP_NAMES.get(op, f'opcode 0x{op:02x}')} record: {err}") from None
            for _, record in batch:
                self.records_read += 1
                yield record
            pos += 9 + length

    def _top_record(self, op: int, body: bytes, schemas: dict[int, Schema],
                    channels: dict[int, str]) -> list[tuple[int, LogRecord]]:
        if op == _OP_CHUNK:
            chunk = _parse(Chunk, body)
            if chunk.compression != "":
                raise ValueError(f"compression {chunk.compression!r}: tugswarm logs are uncompressed")
            if chunk.uncompressed_size != len(chunk.data):
                raise ValueError(f"uncompressed_size {chunk.uncompressed_size} but {len(chunk.data)} bytes of data")
            if chunk.uncompressed_crc == 0 or zlib.crc32(chunk.data) != chunk.uncompressed_crc:
                raise ValueError("chunk CRC mismatch")
            out: list[tuple[int, LogRecord]] = []
            for _, inner_op, inner in _frames(chunk.data, 0, len(chunk.data)):
                if inner_op not in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
                    raise ValueError(f"opcode 0x{inner_op:02x} inside a chunk")
                out.extend(self._data_record(inner_op, inner, schemas, channels))
            return out
        if op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):  # an unchunked writer
            return self._data_record(op, body, schemas, channels)
        if op in (_OP_MESSAGE_INDEX, _OP_METADATA, _OP_ATTACHMENT):
            return []  # indexes and extra records: covered by the data-section CRC, checked at DataEnd
        raise ValueError("not expected in the data section of a tugswarm log")

    @staticmethod
    def _data_record(op: int, body: bytes, schemas: dict[int, Schema],
                     channels: dict[int, str]) -> list[tuple[int, LogRecord]]:
        if op == _OP_SCHEMA:
            schema = _parse(Schema, body)
            schemas[schema.id] = schema
            return []
        if op == _OP_CHANNEL:
            channel = _parse(Channel, body)
            if channel.topic not in CHANNELS or channel.message_encoding != "json":
                raise ValueError(f"unexpected channel {channel.topic!r} ({channel.message_encoding})")
            if channel.schema_id not in schemas:
                raise ValueError(f"channel {channel.topic!r} refers to unknown schema {channel.schema_id}")
            channels[channel.id] = channel.topic
            return []
        if len(body) < _MESSAGE_HEAD.size:
            raise ValueError(f"Message record of {len(body)} bytes")
        channel_id, sequence, _log_time, _publish_time = _MESSAGE_HEAD.unpack_from(body)
        if channel_id not in channels:
            raise ValueError(f"message on unknown channel id {channel_id}")
        return [(sequence, _decode(channels[channel_id], body[_MESSAGE_HEAD.size :]))]

    def _check_tail(self, pos: int, body: bytes) -> None:
        """DataEnd at ``pos``: check the data-section CRC, walk the summary, check the footer CRC."""
        data, end = self._data, len(self._data)
        if len(body) != 4:
            raise self._fail(pos, f"DataEnd record of {len(body)} bytes, not 4")
        (stored,) = struct.unpack("<I", body)
        if stored != 0 and stored != zlib.crc32(data[:pos]):
            raise self._fail(pos, "data-section CRC mismatch: a byte before this offset changed (every chunk passed "
                                  "its own CRC, so the damage is in an index or header record)")
        summary_pos = pos + 9 + 4
        try:
            for f_pos, op, f_body in _frames(data, summary_pos, end - len(_MAGIC)):
                if op == _OP_FOOTER:
                    break
                if op not in _SUMMARY_OPS:
                    raise self._fail(f_pos, f"opcode 0x{op:02x} in the summary section")
            else:
                raise self._fail(end, "no MCAP footer after the data end", truncated=True)
        except ValueError as err:
            raise self._fail(summary_pos, f"summary section: {err}", truncated=True) from None
        if len(f_body) != 20 or f_pos + 9 + 20 != end - len(_MAGIC):
            raise self._fail(f_pos, "the footer is not followed by exactly the closing magic")
        summary_start, _offset_start, crc = struct.unpack("<QQI", f_body)
        if summary_start not in (0, summary_pos):
            raise self._fail(f_pos, f"footer says the summary starts at {summary_start}, it starts at {summary_pos}")
        if crc != 0 and crc != zlib.crc32(data[summary_pos : f_pos + 9 + 16]):
            raise self._fail(f_pos, "summary CRC mismatch (the summary or footer changed)")
        if data[end - len(_MAGIC) :] != _MAGIC:
            raise self._fail(end - len(_MAGIC), "bad closing magic")

    def __iter__(self) -> Iterator[LogRecord]:
        return self.records()


_OP_NAMES = {_OP_CHUNK: "Chunk", _OP_SCHEMA: "Schema", _OP_CHANNEL: "Channel", _OP_MESSAGE: "Message",
             _OP_MESSAGE_INDEX: "MessageIndex", _OP_METADATA: "Metadata", _OP_ATTACHMENT: "Attachment"}


def read_mission_log(path: str | Path) -> tuple[LogHeader, list[LogRecord]]:
    """Read a whole, intact mission log.

    Raises:
        CorruptLogError: the file is damaged or truncated anywhere.
    """
    reader = MissionLogReader(path)
    return reader.header, list(reader.records())
