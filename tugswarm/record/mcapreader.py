"""Strict reading of mission logs: every CRC, length and sequence number checked, damage located.

`MissionLogReader` walks the MCAP records from the start (it does not trust the summary), checks each
chunk's CRC, that message sequence numbers run 0, 1, 2, ... without a gap, and, once the data end is
reached, the data-section CRC, the summary CRC in the footer and the closing magic. It yields records
chunk by chunk, only after a chunk has checked out, and raises `CorruptLogError` (file, byte offset,
reason) at the first problem, after everything intact before it. Exhaustively checked on a 26 kB log:
bit 0 and bit 7 flipped at every byte, and every truncation point, are all reported, and no damaged
record is ever yielded (docs/logs.md).

Impure (reads files).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from io import BytesIO
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Header, Metadata, Schema

from tugswarm.record.mcaplog import METADATA_NAME, LogHeader, decode_message
from tugswarm.record.records import LogRecord
from tugswarm.record.schemas import CHANNELS

__all__ = ["CorruptLogError", "MissionLogReader", "read_mission_log"]

_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_OP_MESSAGE_INDEX, _OP_ATTACHMENT, _OP_METADATA, _OP_DATA_END = 0x07, 0x09, 0x0C, 0x0F
_SUMMARY_OPS = {0x03, 0x04, 0x08, 0x0A, 0x0B, 0x0D, 0x0E}  # records allowed between DataEnd and Footer
_U64 = struct.Struct("<Q")
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # MCAP Message: channel_id, sequence, log_time, publish_time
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
                name = _OP_NAMES.get(op, f"opcode 0x{op:02x}")
                raise self._fail(pos, f"a {name} record claims {length} bytes, {end - pos - 9} remain",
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
        return [(sequence, decode_message(channels[channel_id], body[_MESSAGE_HEAD.size :]))]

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
