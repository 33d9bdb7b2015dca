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
last flush reads back. Chunks carry a CRC of their content, the data section a CRC of itself
(``enable_data_crcs``), the summary a CRC in the footer. Chunks are not compressed: neither zstd
nor lz4 is a dependency, and the CRC covers the bytes as stored.

Reading is `tugswarm.record.mcapreader.MissionLogReader` (strict; damage located by byte offset).

Impure (files).
"""

from __future__ import annotations

import base64
import json
import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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
    ShellOut,
    TickIn,
    ZenohIn,
    ZenohOut,
)
from tugswarm.record.schemas import CHANNELS, LOG_LEVELS, schema_bytes

__all__ = ["LogHeader", "MissionLogWriter", "FORMAT", "FORMAT_VERSION", "METADATA_NAME", "encode_message",
           "decode_message"]

FORMAT = "tugswarm-mission-log"
FORMAT_VERSION = 1
METADATA_NAME = "tugswarm"
_LEVEL_NAMES = {v: k for k, v in LOG_LEVELS.items()}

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
    code_fingerprint: str = ""
    """Hash of the sources and library versions the pump runs on (`tugswarm.record.code_fingerprint`);
    `MissionRecorder` fills it in when the shell leaves it empty."""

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
            "code_fingerprint": self.code_fingerprint,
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
            code_fingerprint=body.get("code_fingerprint", ""),
        )


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def encode_message(record: LogRecord, tug_id: str) -> bytes:
    """The JSON message bytes of a record on its channel (see `tugswarm.record.schemas`)."""
    t = float(record.t)
    # The hot channels are spliced as text (3x faster than json.dumps; a finite float's repr is
    # exactly what json writes, and _ns() has already refused non-finite times).
    if isinstance(record, MavlinkIn | MavlinkOut | ShellOut):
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


def decode_message(topic: str, data: bytes) -> LogRecord:
    """The record of a message on ``topic``. Raises: ValueError/KeyError/TypeError for bad JSON."""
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
    if topic == "shell/mavlink/tx":
        return ShellOut(t, base64.b64decode(body["data"], validate=True))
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
        self._writer.add_message(self._channels[record.channel], ns, encode_message(record, self.header.tug_id), ns,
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
