"""Versioned compact zenoh payloads <-> `tugswarm.core.messages` values, and the zenoh key space.

Wire format (every kind): little-endian ``struct`` layout, byte 0 = schema version (1; tug-state 1 or
2, :data:`KIND_VERSIONS`). Times and
positions are float64; velocities, angles and covariances float32 (plenty for metres and radians,
half the bytes). Strings are fixed 16-byte NUL-padded ASCII for ids, u8-length-prefixed UTF-8 for
the free text of `TugStatus`. Decoders check the version, the exact length, finiteness and enums,
and then let the value's own validation speak; anything wrong raises `DecodeError` with a
countable ``reason`` (``version``, ``length``, ``nan``, ``enum``, ``id``, ``range``).

| kind | layout | bytes |
| --- | --- | --- |
| tug-state v1 | ver, id16, seq u32, t, x, y (f64), vx, vy, cov xx/xy/yy, yaw (f32), phase u8, flags u8 | 71 |
| tug-state v2 | v1 + relay ccw, relay cw (f64 arc coordinates; flags bits 1, 2 say which are set) | 87 |
| tug-state v3 | the v2 layout; flags bits 3, 4: the ccw / cw value is a gap hint, not a verified point | 87 |
| tug-status | ver, id16, seq u32, t f64, phase u8, health u16, dropped/rejected/stale u32, reason, version | 46+ |
| barge-pose | ver, seq u32, t, x, y (f64), yaw, vx, vy, yaw rate, cov xx/xy/yy, var yaw (f32) | 61 |
| fleet-cmd | ver, kind u8, seq u32, t f64, issuer id16, target id16 | 46 |
| sim-clock | ver, seq u32, sim time f64, speed factor f64 | 21 |
| sitl-truth | ver, seq u32, t, x, y (f64), yaw, vx, vy, yaw rate (f32), incidents u32, n u16, n x tug (45) | 51+45n |

Bump the version byte (and the kind's encoding ``;v2``) on any layout change; decoders reject
versions they do not know. tug-state v2 (the ``capture`` law's relay, docs/capture.md §2 L) adds the two
announced free landing points: an unset one is 0.0 on the wire with its flag bit clear (never NaN; a set
bit with a value outside [0, 1e6] m or an unset one that is not 0.0 is refused, reason ``range``). The
encoder writes v1 for a state without announcement, byte for byte as before, so mission logs recorded
before v2 (whose inbound payloads are raw v1 bytes, docs/logs.md) replay with every output identical as
long as nothing announces; the decoder reads both. tug-state v3 (session 8, the relay's gap hints) keeps v2's
layout: a side's value is either the verified point (bit 1 / 2) or a hint (bit 3 / 4), never both (reason
``enum``); the encoder writes v2 when nothing is hinted, so v2 logs replay identically. Pure: struct and
math only.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from typing import Any

from tugswarm.codec.errors import DecodeError
from tugswarm.core.messages import (
    BargePose,
    FleetCommand,
    FleetCommandKind,
    Health,
    Message,
    Phase,
    SimClock,
    SitlTruth,
    TruthTug,
    TugState,
    TugStatus,
    check_tug_id,
)

__all__ = [
    "SCHEMA_VERSION",
    "TUG_STATE_VERSION",
    "KIND_VERSIONS",
    "KINDS",
    "kind_of",
    "encoding_name",
    "encode",
    "decode",
    "tug_state_key",
    "tug_status_key",
    "tug_key_pattern",
    "barge_pose_key",
    "cmd_key",
    "clock_key",
    "truth_key",
    "alive_key",
    "alive_pattern",
    "parse_tug_key",
    "parse_alive_key",
]

SCHEMA_VERSION = 1
"""Version byte of every kind but tug-state (:data:`KIND_VERSIONS`)."""
TUG_STATE_VERSION = 3
"""Newest tug-state layout (2: with the relay's announcement, 3: and its gap hints); the decoder also reads 1, 2."""

_TUG_STATE = struct.Struct("<B16sIdddffffffBB")
_TUG_STATE_V2 = struct.Struct("<B16sIdddffffffBBdd")
_TUG_STATUS = struct.Struct("<B16sIdBHIII")
_BARGE_POSE = struct.Struct("<BIdddffffffff")
_FLEET_CMD = struct.Struct("<BBId16s16s")
_SIM_CLOCK = struct.Struct("<BIdd")
_TRUTH_HEAD = struct.Struct("<BIdddffffIH")
_TRUTH_TUG = struct.Struct("<16sddfffB")
_ATTACHED = 0x01
_RELAY_CCW = 0x02  # tug-state v2 only
_RELAY_CW = 0x04
_HINT_CCW = 0x08  # tug-state v3 only
_HINT_CW = 0x10

KINDS: dict[type, str] = {
    TugState: "tug-state",
    TugStatus: "tug-status",
    BargePose: "barge-pose",
    FleetCommand: "fleet-cmd",
    SimClock: "sim-clock",
    SitlTruth: "sitl-truth",
}
"""Message type -> payload kind name (used in encodings, counters and logs)."""

KIND_VERSIONS: dict[str, int] = {kind: SCHEMA_VERSION for kind in KINDS.values()} | {"tug-state": TUG_STATE_VERSION}
"""Newest version of each kind's layout (what its encoding name says)."""
_READS: dict[str, tuple[int, ...]] = {kind: (SCHEMA_VERSION,) for kind in KINDS.values()} | {"tug-state": (1, 2, 3)}


def kind_of(message: Message) -> str:
    """The payload kind of ``message`` (``"tug-state"``...)."""
    return KINDS[type(message)]


def encoding_name(kind: str) -> str:
    """The zenoh encoding string of a kind: ``application/x-tugswarm-<kind>;v<newest version>``."""
    if kind not in _DECODERS:
        raise ValueError(f"kind: unknown payload kind {kind!r}")
    return f"application/x-tugswarm-{kind};v{KIND_VERSIONS[kind]}"


# ------------------------------------------------------------------ encode


def _id(value: str) -> bytes:
    return value.encode("ascii")  # validated by the dataclass; struct pads to 16 with NULs


def _short_text(value: str, encoding: str) -> bytes:
    raw = value.encode(encoding)
    return bytes([len(raw)]) + raw


def _enc_tug_state(m: TugState) -> bytes:
    flags = _ATTACHED if m.attached else 0
    if m.relay_ccw_m is None and m.relay_cw_m is None and m.hint_ccw_m is None and m.hint_cw_m is None:  # v1 (module doc)
        return _TUG_STATE.pack(1, _id(m.tug_id), m.seq, m.t, m.x_m, m.y_m, m.vx_mps, m.vy_mps,
                               m.cov_xx_m2, m.cov_xy_m2, m.cov_yy_m2, m.yaw_rad, m.phase, flags)
    flags |= (_RELAY_CCW if m.relay_ccw_m is not None else 0) | (_RELAY_CW if m.relay_cw_m is not None else 0)
    flags |= (_HINT_CCW if m.hint_ccw_m is not None else 0) | (_HINT_CW if m.hint_cw_m is not None else 0)
    ccw = m.relay_ccw_m if m.relay_ccw_m is not None else m.hint_ccw_m
    cw = m.relay_cw_m if m.relay_cw_m is not None else m.hint_cw_m
    return _TUG_STATE_V2.pack(3 if flags & (_HINT_CCW | _HINT_CW) else 2, _id(m.tug_id), m.seq, m.t, m.x_m, m.y_m,
                              m.vx_mps, m.vy_mps, m.cov_xx_m2, m.cov_xy_m2, m.cov_yy_m2, m.yaw_rad, m.phase, flags,
                              0.0 if ccw is None else ccw, 0.0 if cw is None else cw)


def _enc_tug_status(m: TugStatus) -> bytes:
    head = _TUG_STATUS.pack(SCHEMA_VERSION, _id(m.tug_id), m.seq, m.t, m.phase, m.health, m.dropped,
                            m.rejected, m.stale)
    return head + _short_text(m.reason, "utf-8") + _short_text(m.version, "ascii")


def _enc_barge_pose(m: BargePose) -> bytes:
    return _BARGE_POSE.pack(SCHEMA_VERSION, m.seq, m.t, m.x_m, m.y_m, m.yaw_rad, m.vx_mps, m.vy_mps,
                            m.yaw_rate_radps, m.cov_xx_m2, m.cov_xy_m2, m.cov_yy_m2, m.var_yaw_rad2)


def _enc_fleet_cmd(m: FleetCommand) -> bytes:
    return _FLEET_CMD.pack(SCHEMA_VERSION, m.kind, m.seq, m.t, _id(m.issuer), _id(m.target))


def _enc_sim_clock(m: SimClock) -> bytes:
    return _SIM_CLOCK.pack(SCHEMA_VERSION, m.seq, m.sim_time_s, m.speed_factor)


def _enc_truth(m: SitlTruth) -> bytes:
    parts = [_TRUTH_HEAD.pack(SCHEMA_VERSION, m.seq, m.t, m.barge_x_m, m.barge_y_m, m.barge_yaw_rad,
                              m.barge_vx_mps, m.barge_vy_mps, m.barge_yaw_rate_radps, m.incidents, len(m.tugs))]
    parts.extend(_TRUTH_TUG.pack(_id(g.tug_id), g.x_m, g.y_m, g.yaw_rad, g.vx_mps, g.vy_mps,
                                 _ATTACHED if g.attached else 0) for g in m.tugs)
    return b"".join(parts)


_ENCODERS: dict[type, Callable[[Any], bytes]] = {
    TugState: _enc_tug_state,
    TugStatus: _enc_tug_status,
    BargePose: _enc_barge_pose,
    FleetCommand: _enc_fleet_cmd,
    SimClock: _enc_sim_clock,
    SitlTruth: _enc_truth,
}


def encode(message: Message) -> bytes:
    """A message value -> its versioned payload bytes.

    Raises:
        TypeError: not a `tugswarm.core.messages` value.
        ValueError: a float does not fit float32 (e.g. a covariance above 3.4e38): a caller bug.
    """
    encoder = _ENCODERS.get(type(message))
    if encoder is None:
        raise TypeError(f"message: not a fleet message: {message!r}")
    try:
        return encoder(message)
    except (struct.error, OverflowError) as err:
        raise ValueError(f"{KINDS[type(message)]}: does not fit the wire format: {err}") from err


# ------------------------------------------------------------------ decode


def _fixed(kind: str, data: bytes, layout: struct.Struct) -> tuple[Any, ...]:
    if len(data) != layout.size:
        raise DecodeError(kind, "length", f"{len(data)} bytes, want {layout.size}")
    return layout.unpack(data)


def _check_floats(kind: str, values: tuple[float, ...]) -> None:
    # One sum instead of a loop: NaN and inf propagate through it (inf - inf is NaN). A sum can also
    # overflow for values near 1e308, which the range checks would reject anyway.
    if not math.isfinite(sum(values)):
        raise DecodeError(kind, "nan", repr(values))


def _dec_id(kind: str, raw: bytes, allow_empty: bool = False) -> str:
    text = raw.rstrip(b"\x00")
    if allow_empty and not text:
        return ""
    try:
        value = text.decode("ascii")
        check_tug_id("id", value)
    except (UnicodeDecodeError, ValueError) as err:
        raise DecodeError(kind, "id", repr(raw)) from err
    return value


def _enum(kind: str, cls: Any, value: int) -> Any:
    try:
        return cls(value)
    except ValueError as err:
        raise DecodeError(kind, "enum", f"{cls.__name__} {value}") from err


def _dec_tug_state(data: bytes) -> TugState:
    k = "tug-state"
    version = data[0]  # one that decode() knows
    v = _fixed(k, data, _TUG_STATE_V2 if version >= 2 else _TUG_STATE)
    _check_floats(k, v[3:12] + v[14:16])
    flags = v[13]
    allowed = {1: _ATTACHED, 2: _ATTACHED | _RELAY_CCW | _RELAY_CW}.get(
        version, _ATTACHED | _RELAY_CCW | _RELAY_CW | _HINT_CCW | _HINT_CW)
    if flags & ~allowed:
        raise DecodeError(k, "enum", f"flags {flags:#x}")
    relay: list[float | None] = [None, None]
    hint: list[float | None] = [None, None]
    if version >= 2:
        for side, (bit, hint_bit) in enumerate(((_RELAY_CCW, _HINT_CCW), (_RELAY_CW, _HINT_CW))):
            value = v[14 + side]
            if flags & bit and flags & hint_bit:
                raise DecodeError(k, "enum", f"flags {flags:#x}: a point and a hint on one side")
            if flags & bit:
                relay[side] = value  # its range: the TugState's own validation (reason "range")
            elif flags & hint_bit:
                hint[side] = value
            elif value != 0.0:
                raise DecodeError(k, "range", f"relay value {value!r} without its flag")
    return TugState(tug_id=_dec_id(k, v[1]), seq=v[2], t=v[3], x_m=v[4], y_m=v[5], vx_mps=v[6], vy_mps=v[7],
                    cov_xx_m2=v[8], cov_xy_m2=v[9], cov_yy_m2=v[10], yaw_rad=v[11], phase=_enum(k, Phase, v[12]),
                    attached=bool(flags & _ATTACHED), relay_ccw_m=relay[0], relay_cw_m=relay[1],
                    hint_ccw_m=hint[0], hint_cw_m=hint[1])


def _dec_tug_status(data: bytes) -> TugStatus:
    k = "tug-status"
    n = _TUG_STATUS.size
    if len(data) < n + 2:
        raise DecodeError(k, "length", f"{len(data)} bytes, want >= {n + 2}")
    v = _TUG_STATUS.unpack(data[:n])
    _check_floats(k, v[3:4])
    reason_len = data[n]
    version_at = n + 1 + reason_len
    if len(data) < version_at + 1 or len(data) != version_at + 1 + data[version_at]:
        raise DecodeError(k, "length", f"{len(data)} bytes do not match the string lengths")
    try:
        reason = bytes(data[n + 1 : version_at]).decode("utf-8")
        version = bytes(data[version_at + 1 :]).decode("ascii")
    except UnicodeDecodeError as err:
        raise DecodeError(k, "text", str(err)) from err
    health = v[5]
    if health & ~sum(Health):
        raise DecodeError(k, "enum", f"health {health:#x}")
    return TugStatus(tug_id=_dec_id(k, v[1]), seq=v[2], t=v[3], phase=_enum(k, Phase, v[4]), health=Health(health),
                     reason=reason, dropped=v[6], rejected=v[7], stale=v[8], version=version)


def _dec_barge_pose(data: bytes) -> BargePose:
    k = "barge-pose"
    v = _fixed(k, data, _BARGE_POSE)
    _check_floats(k, v[2:13])
    return BargePose(seq=v[1], t=v[2], x_m=v[3], y_m=v[4], yaw_rad=v[5], vx_mps=v[6], vy_mps=v[7],
                     yaw_rate_radps=v[8], cov_xx_m2=v[9], cov_xy_m2=v[10], cov_yy_m2=v[11], var_yaw_rad2=v[12])


def _dec_fleet_cmd(data: bytes) -> FleetCommand:
    k = "fleet-cmd"
    v = _fixed(k, data, _FLEET_CMD)
    _check_floats(k, v[3:4])
    return FleetCommand(kind=_enum(k, FleetCommandKind, v[1]), seq=v[2], t=v[3], issuer=_dec_id(k, v[4]),
                        target=_dec_id(k, v[5], allow_empty=True))


def _dec_sim_clock(data: bytes) -> SimClock:
    k = "sim-clock"
    v = _fixed(k, data, _SIM_CLOCK)
    _check_floats(k, v[2:4])
    return SimClock(seq=v[1], sim_time_s=v[2], speed_factor=v[3])


def _dec_truth(data: bytes) -> SitlTruth:
    k = "sitl-truth"
    head = _TRUTH_HEAD.size
    if len(data) < head:
        raise DecodeError(k, "length", f"{len(data)} bytes, want >= {head}")
    v = _TRUTH_HEAD.unpack(data[:head])
    count = v[10]
    if len(data) != head + count * _TRUTH_TUG.size:
        raise DecodeError(k, "length", f"{len(data)} bytes for {count} tugs")
    _check_floats(k, v[2:9])
    tugs = []
    for i in range(count):
        g = _TRUTH_TUG.unpack_from(data, head + i * _TRUTH_TUG.size)
        _check_floats(k, g[1:6])
        if g[6] & ~_ATTACHED:
            raise DecodeError(k, "enum", f"flags {g[6]:#x}")
        tugs.append(TruthTug(tug_id=_dec_id(k, g[0]), x_m=g[1], y_m=g[2], yaw_rad=g[3], vx_mps=g[4], vy_mps=g[5],
                             attached=bool(g[6] & _ATTACHED)))
    return SitlTruth(seq=v[1], t=v[2], barge_x_m=v[3], barge_y_m=v[4], barge_yaw_rad=v[5], barge_vx_mps=v[6],
                     barge_vy_mps=v[7], barge_yaw_rate_radps=v[8], incidents=v[9], tugs=tuple(tugs))


_DECODERS: dict[str, Callable[[bytes], Message]] = {
    "tug-state": _dec_tug_state,
    "tug-status": _dec_tug_status,
    "barge-pose": _dec_barge_pose,
    "fleet-cmd": _dec_fleet_cmd,
    "sim-clock": _dec_sim_clock,
    "sitl-truth": _dec_truth,
}


def decode(kind: str, data: bytes | bytearray | memoryview) -> Message:
    """Payload bytes of ``kind`` -> the message value.

    Raises:
        DecodeError: wrong version, wrong length, NaN/inf, bad enum or id, or a value out of range.
        ValueError: ``kind`` is not a known kind (a caller bug, not remote garbage).
    """
    decoder = _DECODERS.get(kind)
    if decoder is None:
        raise ValueError(f"kind: unknown payload kind {kind!r}")
    data = bytes(data)
    if not data:
        raise DecodeError(kind, "length", "empty payload")
    if data[0] not in _READS[kind]:
        want = " or ".join(map(str, _READS[kind]))
        raise DecodeError(kind, "version", f"got {data[0]}, want {want}")
    try:
        return decoder(data)
    except DecodeError:
        raise
    except ValueError as err:  # the value's own validation: a range or PSD violation
        raise DecodeError(kind, "range", str(err)) from err


# ------------------------------------------------------------------ key space (architecture.md)


def _prefix(fleet: str) -> str:
    # The config allows letters, digits, '-' and '_' (any length); what matters here is one clean
    # key chunk: no '/', no wildcard or special characters ('*', '$', '?', '#').
    if not fleet or not all(c.isalnum() or c in "-_" for c in fleet):
        raise ValueError(f"fleet: must be a non-empty word of letters, digits, '-' or '_', got {fleet!r}")
    return f"tugswarm/{fleet}"


def tug_state_key(fleet: str, tug_id: str) -> str:
    """``tugswarm/<fleet>/tug/<id>/state``."""
    check_tug_id("tug_id", tug_id)
    return f"{_prefix(fleet)}/tug/{tug_id}/state"


def tug_status_key(fleet: str, tug_id: str) -> str:
    """``tugswarm/<fleet>/tug/<id>/status``."""
    check_tug_id("tug_id", tug_id)
    return f"{_prefix(fleet)}/tug/{tug_id}/status"


def tug_key_pattern(fleet: str, leaf: str = "state") -> str:
    """Key expression matching every tug's ``leaf`` (``state`` or ``status``)."""
    return f"{_prefix(fleet)}/tug/*/{leaf}"


def barge_pose_key(fleet: str) -> str:
    """``tugswarm/<fleet>/barge/pose``."""
    return f"{_prefix(fleet)}/barge/pose"


def cmd_key(fleet: str) -> str:
    """``tugswarm/<fleet>/cmd``."""
    return f"{_prefix(fleet)}/cmd"


def clock_key(fleet: str) -> str:
    """``tugswarm/<fleet>/clock``."""
    return f"{_prefix(fleet)}/clock"


def truth_key(fleet: str) -> str:
    """``tugswarm/<fleet>/sitl/truth``."""
    return f"{_prefix(fleet)}/sitl/truth"


def alive_key(fleet: str, role: str, node_id: str) -> str:
    """Liveliness token ``tugswarm/<fleet>/alive/<role>/<id>`` (role: ``tug``, ``barge``, ``launcher``...)."""
    check_tug_id("role", role)
    check_tug_id("node_id", node_id)
    return f"{_prefix(fleet)}/alive/{role}/{node_id}"


def alive_pattern(fleet: str, role: str = "*") -> str:
    """Key expression matching every liveliness token of ``role`` (default: every role)."""
    return f"{_prefix(fleet)}/alive/{role}/*"


def parse_tug_key(key: str) -> tuple[str, str, str] | None:
    """``tugswarm/<fleet>/tug/<id>/<leaf>`` -> (fleet, id, leaf); None for any other key.

    Receivers compare the key's id with the payload's ``tug_id`` and reject a mismatch (a payload
    that claims to be another tug).
    """
    parts = key.split("/")
    if len(parts) != 5 or parts[0] != "tugswarm" or parts[2] != "tug":
        return None
    return parts[1], parts[3], parts[4]


def parse_alive_key(key: str) -> tuple[str, str, str] | None:
    """``tugswarm/<fleet>/alive/<role>/<id>`` -> (fleet, role, id); None for any other key."""
    parts = key.split("/")
    if len(parts) != 5 or parts[0] != "tugswarm" or parts[2] != "alive":
        return None
    return parts[1], parts[3], parts[4]
