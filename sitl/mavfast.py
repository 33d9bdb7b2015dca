"""MAVLink 2 packing and parsing fast paths for the SITL's hot messages, byte for byte pymavlink's.

Why: pymavlink spends ~9 us (this machine, under load) building and packing one telemetry message and
~17 us parsing one incoming frame, mostly Python bookkeeping around two ``struct`` calls and a CRC. With
~15 messages per vehicle per second out and a setpoint per tug at 10 Hz in, that was a fifth of the
SITL's step cost at 20 tugs. Both directions here use pymavlink's own message tables (field order, wire
``struct`` format, CRC_EXTRA, extension defaults) and its CRC function; ``tests/sitl/test_mavfast.py``
checks the bytes and the decoded messages against pymavlink's for every message the SITL sends.

- :class:`FastEncoder` stands in for a ``MAVLink`` object's ``*_encode`` methods: for a message without
  numeric arrays or target fields (all periodic telemetry) it returns a :class:`Frame` (message class
  plus arguments, no object built); :func:`pack_frame` turns that into the exact bytes
  ``msg.pack(mav)`` would give (trailing-zero truncation, header, CRC; never signed). Anything else is
  delegated to the real ``MAVLink`` object.
- :func:`parse_datagram` decodes a datagram made only of complete, unsigned, CRC-valid MAVLink 2 frames
  of known ids into the message objects pymavlink's ``decode`` would return; for anything else (partial
  frames, MAVLink 1, signing, garbage, bad CRC) it returns None and the caller gives the whole datagram
  to pymavlink's parser, so every error path stays pymavlink's.

Pure: bytes in, bytes or message objects out.
"""

from __future__ import annotations

import inspect
import struct
from operator import itemgetter
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

__all__ = ["FastEncoder", "Frame", "pack_frame", "parse_datagram"]

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_MAGIC = mavlink2.PROTOCOL_MARKER_V2
_MCRF4XX = getattr(mavlink2, "mcrf4xx", None)  # pymavlink's C CRC (fastcrc) when it has one


def _crc(buf: bytes) -> int:
    if _MCRF4XX is not None:
        return _MCRF4XX(buf, 0xFFFF)
    return mavlink2.x25crc(buf).crc


class _Spec(NamedTuple):
    cls: type
    msgid: int
    crc_extra: bytes
    struct: struct.Struct
    defaults: tuple
    """Values of the trailing (extension) arguments a short call leaves out."""
    wire: Any
    """itemgetter from the call-order arguments to the wire order."""
    nargs: int


class Frame(NamedTuple):
    """A message to pack: its spec and its ``*_encode`` arguments (call order)."""

    spec: _Spec
    args: tuple


_SPECS: dict[type, _Spec | None] = {}


def _spec(cls: type) -> _Spec | None:
    """The packing recipe of ``cls`` (memoised: a pure function of pymavlink's class), or None when it has
    numeric arrays or target fields (left to pymavlink)."""
    if cls not in _SPECS:
        _SPECS[cls] = _make_spec(cls)
    return _SPECS[cls]


def _make_spec(cls: type) -> _Spec | None:
    names = list(cls.fieldnames)
    if "target_system" in names or "target_component" in names:
        return None  # the vehicle routes targeted messages by their target: keep them real objects
    types = dict(zip(names, cls.fieldtypes, strict=True))  # fieldtypes are in call order, array_lengths in wire order
    for name, length in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True):
        if length and types[name] != "char":
            return None
    params = list(inspect.signature(cls.__init__).parameters.values())[1:]
    defaults = tuple(p.default for p in params if p.default is not inspect.Parameter.empty)
    wire = [names.index(n) for n in cls.ordered_fieldnames]
    getter = itemgetter(*wire) if len(wire) > 1 else (lambda args, _i=wire[0]: (args[_i],))
    return _Spec(cls, cls.id, bytes((cls.crc_extra,)), cls.unpacker, defaults, getter, len(names))


def pack_frame(frame: Frame, seq: int, sysid: int, compid: int) -> bytes:
    """The bytes of ``MAVLink_message._pack`` (MAVLink 2, unsigned) for ``frame``."""
    spec, args = frame
    if len(args) != spec.nargs:
        missing = spec.nargs - len(args)
        if missing < 0 or missing > len(spec.defaults):
            raise TypeError(f"{spec.cls.msgname}: {len(args)} arguments for {spec.nargs} fields")
        args = args + spec.defaults[-missing:]
    payload = spec.struct.pack(*spec.wire(args))
    payload = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 drops trailing zeros, keeps one byte
    msgid = spec.msgid
    header = _HEADER.pack(_MAGIC, len(payload), 0, 0, seq, sysid, compid, msgid & 0xFFFF, msgid >> 16)
    body = header + payload
    return body + _CRC.pack(_crc(body[1:] + spec.crc_extra))


class FastEncoder:
    """``mav.<name>_encode`` that returns a :class:`Frame` for the messages :func:`pack_frame` handles.

    Args:
        mav: the real pymavlink ``MAVLink`` object (every other attribute is its).
    """

    def __init__(self, mav: mavlink2.MAVLink) -> None:
        self._mav = mav

    def __getattr__(self, name: str) -> Any:
        # called once per name: the function found is cached as an instance attribute
        fn = getattr(self._mav, name)
        if name.endswith("_encode"):
            cls = _CLASS_BY_ENCODER.get(name)
            spec = _spec(cls) if cls is not None else None
            if spec is not None:
                def fast(*args: Any, _spec: _Spec = spec) -> Frame:
                    return Frame(_spec, args)

                fn = fast
        self.__dict__[name] = fn
        return fn


_CLASS_BY_ENCODER = {cls.msgname.lower() + "_encode": cls for cls in mavlink2.mavlink_map.values()}


class _Decoder(NamedTuple):
    cls: type
    crc_extra: bytes
    struct: struct.Struct
    order: Any
    """itemgetter from the wire order to the call order (no arrays), or None (arrays: pymavlink's rules)."""
    chars: tuple[int, ...]
    """Call-order indices of the char fields (their trailing NULs are stripped, as pymavlink does)."""


def _decoder(cls: type) -> _Decoder:
    plain = sum(cls.lengths) == len(cls.lengths)
    order = itemgetter(*cls.orders) if plain and len(cls.orders) > 1 else None
    chars = tuple(i for i, ftype in enumerate(cls.fieldtypes) if ftype == "char")
    return _Decoder(cls, bytes((cls.crc_extra,)), cls.unpacker, order, chars)


_DECODERS: dict[int, _Decoder] = {}


def _decode(d: _Decoder, frame: bytes, crc: int) -> mavlink2.MAVLink_message:
    """``MAVLink.decode`` of one valid unsigned MAVLink 2 frame (same object, same attributes)."""
    size = d.struct.size
    payload = frame[10:-2]
    if len(payload) < size:
        payload += bytes(size - len(payload))
    t = d.struct.unpack(payload[:size])
    if d.order is not None:
        fields = list(d.order(t))
    elif len(t) == 1:
        fields = [t[0]]
    else:  # arrays: pymavlink's own regrouping
        fields = []
        lengths = d.cls.lengths
        for order in d.cls.orders:
            n = lengths[order]
            tip = sum(lengths[:order])
            fields.append(t[tip] if n == 1 or isinstance(t[tip], bytes) else list(t[tip:tip + n]))
    for i in d.chars:
        if isinstance(fields[i], bytes):
            fields[i] = fields[i].rstrip(b"\x00")
    m = d.cls(*fields)
    msgbuf = bytearray(frame)
    m._signed = False
    m._msgbuf = msgbuf
    m._payload = msgbuf[6:-2]  # sic: pymavlink's decode slices the v2 payload this way
    m._crc = crc
    m._header = mavlink2.MAVLink_header(frame[7] | frame[8] << 8 | frame[9] << 16, 0, frame[3], frame[1], frame[4],
                                        frame[5], frame[6])
    return m


def parse_datagram(data: bytes) -> list[mavlink2.MAVLink_message] | None:
    """Messages of a datagram of whole valid MAVLink 2 frames; None if it is anything else."""
    if mavlink2.MAVLINK_IGNORE_CRC or not data:
        return None
    out = []
    pos, end = 0, len(data)
    while pos < end:
        if end - pos < 12 or data[pos] != _MAGIC or data[pos + 2]:  # short, not v2, or flags (signed)
            return None
        stop = pos + data[pos + 1] + 12
        if stop > end:
            return None
        frame = data if pos == 0 and stop == end else data[pos:stop]
        msgid = frame[7] | frame[8] << 8 | frame[9] << 16
        d = _DECODERS.get(msgid)
        if d is None:
            cls = mavlink2.mavlink_map.get(msgid)
            if cls is None:
                return None
            d = _DECODERS[msgid] = _decoder(cls)
        crc = frame[-2] | frame[-1] << 8
        if _crc(frame[1:-2] + d.crc_extra) != crc:
            return None
        try:
            out.append(_decode(d, frame, crc))
        except Exception:  # noqa: BLE001 - pymavlink's parser will produce its own BAD_DATA for it
            return None
        pos = stop
    return out
