"""MAVLink telemetry logs (``.tlog``): every MAVLink frame a daemon received from and sent to its autopilot.

The format is the one QGroundControl, MAVProxy and pymavlink's ``mavutil.mavlogfile`` use: for each
packet, an 8-byte **big-endian** unsigned count of **microseconds since the UNIX epoch**, followed by
the raw MAVLink frame (v1 or v2, signature included). Nothing else: no file header, no direction
flag (MAVProxy interleaves both directions the same way; tell them apart by source component, the
daemon is compid 191). ``mavlogdump.py telemetry.tlog`` and MAVExplorer read it as it is.

Framing: received bytes arrive in any split (a datagram holding several frames, a serial chunk
ending mid-frame), and a tlog entry must hold exactly one frame, so each direction keeps its own
framer (`_Framer`: MAVLink's length byte and CRC, as pymavlink's parser frames, without decoding the
fields) and every complete frame is written with its raw bytes. Bytes that are not a frame (garbage,
bad CRC) are counted in `TlogWriter.skipped` and not written: a tlog entry that does not parse would
make readers lose their timestamp alignment. The mission log keeps those bytes anyway.

Time: the core's clock ``t`` is monotonic (or sim) seconds; the writer adds ``epoch_offset_s`` (the
shell measures ``time.time() - t`` once at start, or uses the run's start epoch under a sim clock)
to get the UNIX time of the entry.

Crash safety: the file is flushed every ``flush_every`` frames and on `TlogWriter.close`; a daemon
killed in between leaves whole entries plus at most one partial entry at the end, which pymavlink
readers stop at.

Impure (writes a file).
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from pymavlink.dialects.v20 import ardupilotmega as _ml

__all__ = ["TlogWriter", "read_tlog", "split_frames", "TLOG_TIMESTAMP"]

TLOG_TIMESTAMP = struct.Struct(">Q")
"""The 8-byte big-endian microsecond UNIX timestamp before each frame."""


class _Framer:
    """Splits a byte stream into whole MAVLink frames, checked by their CRC.

    Framing by the length byte, as pymavlink's parser does, but without decoding the fields (a
    third of the cost): find a start byte, wait for the whole frame, check its CRC (with the
    message's CRC_EXTRA from the ardupilotmega dialect). A bad CRC, or a message id the dialect does
    not know (its CRC cannot be checked), means the start byte was garbage: skip it, look further.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.skipped = 0

    def feed(self, data: bytes) -> list[bytes]:
        buf = self._buf
        buf += data
        frames: list[bytes] = []
        pos, n = 0, len(buf)
        while pos < n:
            stx = buf[pos]
            if stx != _ml.PROTOCOL_MARKER_V2 and stx != _ml.PROTOCOL_MARKER_V1:
                nxt = _next_stx(buf, pos + 1)
                self.skipped += 1
                pos = n if nxt < 0 else nxt
                continue
            if pos + 3 > n:
                break
            length = _frame_length(buf, pos)
            assert length is not None
            if pos + length > n:
                break
            frame = bytes(buf[pos : pos + length])
            if _crc_ok(frame):
                frames.append(frame)
                pos += length
            else:
                self.skipped += 1
                nxt = _next_stx(buf, pos + 1)
                pos = n if nxt < 0 else nxt
        del buf[:pos]
        return frames


def _next_stx(buf: bytearray, start: int) -> int:
    a = buf.find(_ml.PROTOCOL_MARKER_V2, start)
    b = buf.find(_ml.PROTOCOL_MARKER_V1, start)
    return b if a < 0 else a if b < 0 else min(a, b)


def _crc_ok(frame: bytes) -> bool:
    if frame[0] == _ml.PROTOCOL_MARKER_V2:
        header, msg_id = _ml.HEADER_LEN_V2, frame[7] | frame[8] << 8 | frame[9] << 16
        signed = frame[2] & _ml.MAVLINK_IFLAG_SIGNED
    else:
        header, msg_id, signed = _ml.HEADER_LEN_V1, frame[5], 0
    msg_type = _ml.mavlink_map.get(msg_id)
    if msg_type is None:
        return False  # unknown to ardupilotmega: uncheckable, and far more often garbage than a frame
    end = header + frame[1]
    crc = _ml.x25crc(frame[1:end] + bytes([msg_type.crc_extra])).crc
    return crc == (frame[end] | frame[end + 1] << 8) and (not signed or len(frame) == end + 2 + 13)


def split_frames(data: bytes) -> list[bytes]:
    """The whole MAVLink frames in ``data`` (a helper for tests and tools)."""
    return _Framer().feed(data)


class TlogWriter:
    """Appends timestamped MAVLink frames to a ``.tlog`` file.

    Args:
        path: the file to create (truncated if it exists).
        epoch_offset_s: UNIX time minus core time [s]; entry time = ``t + epoch_offset_s``.
        flush_every: flush the file after this many frames.

    Attributes:
        frames: frames written.
        skipped: received chunks of bytes that were not a frame (not written).
    """

    def __init__(self, path: str | Path, *, epoch_offset_s: float = 0.0, flush_every: int = 50) -> None:
        if flush_every < 1:
            raise ValueError(f"flush_every: must be >= 1, got {flush_every!r}")
        self.path = Path(path)
        self.epoch_offset_s = float(epoch_offset_s)
        self.flush_every = flush_every
        self.frames = 0
        self._file: BinaryIO | None = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        self._rx = _Framer()
        self._tx = _Framer()
        self._since_flush = 0

    @property
    def skipped(self) -> int:
        return self._rx.skipped + self._tx.skipped

    def _stamp(self, t: float) -> bytes:
        usec = round((t + self.epoch_offset_s) * 1e6)
        if not 0 <= usec < 2**64:
            raise ValueError(f"t: {t!r} + epoch_offset_s {self.epoch_offset_s!r} is not a UNIX time")
        return TLOG_TIMESTAMP.pack(usec)

    def _write(self, t: float, frames: list[bytes]) -> None:
        if self._file is None:
            raise ValueError(f"{self.path}: the tlog writer is closed")
        if not frames:
            return
        stamp = self._stamp(t)
        self._file.write(b"".join(stamp + frame for frame in frames))
        self.frames += len(frames)
        self._since_flush += len(frames)
        if self._since_flush >= self.flush_every:
            self.flush()

    def write_rx(self, t: float, data: bytes) -> None:
        """Log bytes received from the autopilot at core time ``t`` [s] (any split)."""
        self._write(t, self._rx.feed(data))

    def write_tx(self, t: float, data: bytes) -> None:
        """Log bytes sent to the autopilot at core time ``t`` [s]."""
        self._write(t, self._tx.feed(data))

    def flush(self) -> None:
        """Hand everything written so far to the operating system."""
        if self._file is not None:
            self._file.flush()
        self._since_flush = 0

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if self._file is not None:
            self._file.flush()
            self._file.close()
            self._file = None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_tlog(path: str | Path) -> Iterator[tuple[float, bytes]]:
    """Yield ``(unix_time_s, frame)`` for each whole entry of a tlog (stops at a partial last entry).

    Raises:
        ValueError: an entry whose bytes are not one MAVLink frame (names the file and the offset).
    """
    data = Path(path).read_bytes()
    pos = 0
    while pos + TLOG_TIMESTAMP.size + 1 <= len(data):
        (usec,) = TLOG_TIMESTAMP.unpack_from(data, pos)
        start = pos + TLOG_TIMESTAMP.size
        length = _frame_length(data, start)
        if length is None:
            raise ValueError(f"{path}: byte {start}: not the start of a MAVLink frame")
        if start + length > len(data):
            return  # a partial last entry: the writer was killed mid-write
        yield usec * 1e-6, data[start : start + length]
        pos = start + length


def _frame_length(data: bytes, start: int) -> int | None:
    if start + 3 > len(data):
        return None if start >= len(data) else len(data) + 1  # too short to tell: treat as partial
    stx = data[start]
    if stx == _ml.PROTOCOL_MARKER_V2:
        signed = data[start + 2] & _ml.MAVLINK_IFLAG_SIGNED
        return _ml.HEADER_LEN_V2 + data[start + 1] + 2 + (_ml.MAVLINK_SIGNATURE_BLOCK_LEN if signed else 0)
    if stx == _ml.PROTOCOL_MARKER_V1:
        return _ml.HEADER_LEN_V1 + data[start + 1] + 2
    return None
