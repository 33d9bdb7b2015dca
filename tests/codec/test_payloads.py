"""Zenoh payloads: layouts, round trips, rejection of bad bytes (each a DecodeError), key space."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tugswarm.codec import payloads as p
from tugswarm.codec.errors import DecodeError
from tugswarm.core.messages import (
    BargePose,
    FleetCommand,
    FleetCommandKind,
    Health,
    Phase,
    SimClock,
    SitlTruth,
    TruthTug,
    TugState,
    TugStatus,
)


def _state(**kw) -> TugState:
    base = dict(tug_id="tug1", seq=7, t=12.25, x_m=-3.5, y_m=4.0, vx_mps=0.25, vy_mps=-0.5, cov_xx_m2=0.0625,
                cov_xy_m2=0.015625, cov_yy_m2=0.09375, yaw_rad=1.5, phase=Phase.APPROACH, attached=False)
    base.update(kw)
    return TugState(**base)


SAMPLES = [
    _state(),
    _state(phase=Phase.ATTACHED, attached=True, relay_ccw_m=3.25, relay_cw_m=0.0),  # v2: with the relay
    _state(phase=Phase.ATTACHED, attached=True, relay_cw_m=17.5),
    _state(phase=Phase.ATTACHED, attached=True, relay_ccw_m=3.25, hint_cw_m=30.5),  # v3: with a gap hint
    TugStatus(tug_id="tug-02", seq=1, t=3.0, phase=Phase.HOLD, health=Health.BARGE_STALE | Health.LINK_LOST,
              reason="barge pose stale (2.1 s) — holding", dropped=3, rejected=2, stale=1, version="0.1.0"),
    BargePose(seq=9, t=1.5, x_m=10.0, y_m=-2.0, yaw_rad=0.5, vx_mps=0.125, vy_mps=0.0, yaw_rate_radps=0.0078125,
              cov_xx_m2=0.25, cov_xy_m2=0.0, cov_yy_m2=0.25, var_yaw_rad2=0.0009765625),
    FleetCommand(kind=FleetCommandKind.START, seq=1, t=100.0, issuer="launcher"),
    FleetCommand(kind=FleetCommandKind.HOLD, seq=2, t=101.0, issuer="op1", target="tug3"),
    SimClock(seq=5, sim_time_s=42.5, speed_factor=4.0),
    SitlTruth(seq=1, t=2.0, barge_x_m=0.0, barge_y_m=0.0, barge_yaw_rad=0.0, barge_vx_mps=0.0, barge_vy_mps=0.0,
              barge_yaw_rate_radps=0.0, incidents=0,
              tugs=(TruthTug(tug_id="tug1", x_m=1.0, y_m=2.0, yaw_rad=0.5, vx_mps=0.0, vy_mps=0.0, attached=True),
                    TruthTug(tug_id="tug2", x_m=-1.0, y_m=2.0, yaw_rad=0.0, vx_mps=0.5, vy_mps=0.0, attached=False))),
]


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip(msg) -> None:
    kind = p.kind_of(msg)
    data = p.encode(msg)
    relay = isinstance(msg, TugState) and (msg.relay_ccw_m, msg.relay_cw_m) != (None, None)
    hint = isinstance(msg, TugState) and (msg.hint_ccw_m, msg.hint_cw_m) != (None, None)
    assert data[0] == (3 if hint else 2 if relay else p.SCHEMA_VERSION)
    assert p.decode(kind, data) == msg
    assert p.decode(kind, bytearray(data)) == msg and p.decode(kind, memoryview(data)) == msg


def test_documented_sizes() -> None:
    sizes = {p.kind_of(m): len(p.encode(m)) for m in SAMPLES[4:] + SAMPLES[:1] if not isinstance(m, (TugStatus, SitlTruth))}
    assert sizes == {"tug-state": 71, "barge-pose": 61, "fleet-cmd": 46, "sim-clock": 21}  # tug-state v1
    assert len(p.encode(SAMPLES[1])) == len(p.encode(SAMPLES[2])) == len(p.encode(SAMPLES[3])) == 87
    assert len(p.encode(SAMPLES[-1])) == 51 + 2 * 45


def test_tug_state_layout_is_the_documented_one() -> None:
    m = _state(attached=True)
    expected = (bytes([1]) + b"tug1" + bytes(12) + struct.pack("<I", 7) + struct.pack("<3d", 12.25, -3.5, 4.0)
                + struct.pack("<6f", 0.25, -0.5, 0.0625, 0.015625, 0.09375, 1.5) + bytes([Phase.APPROACH, 1]))
    assert p.encode(m) == expected


_V1_STATE = (bytes([1]) + b"tug1" + bytes(12) + struct.pack("<I", 7) + struct.pack("<3d", 12.25, -3.5, 4.0)
             + struct.pack("<6f", 0.25, -0.5, 0.0625, 0.015625, 0.09375, 1.5) + bytes([Phase.ATTACHED, 1]))
"""A tug-state as every daemon wrote it before v2 (what older mission logs hold as raw inbound bytes)."""


def test_tug_state_v2_layout_is_the_documented_one_and_v1_is_still_read() -> None:
    m = _state(phase=Phase.ATTACHED, attached=True, relay_ccw_m=3.25)
    expected = bytes([2]) + _V1_STATE[1:-1] + bytes([0x01 | 0x02]) + struct.pack("<2d", 3.25, 0.0)
    assert p.encode(m) == expected
    both = p.encode(_state(relay_ccw_m=1.0, relay_cw_m=2.0, attached=True, phase=Phase.ATTACHED))
    assert both[70] == 0x07 and struct.unpack("<2d", both[71:]) == (1.0, 2.0)
    # nothing announced: the v1 bytes, exactly (old logs replay identically), and the old payload decodes
    old = p.decode("tug-state", _V1_STATE)
    assert old == _state(phase=Phase.ATTACHED, attached=True) and old.relay_ccw_m is None and old.relay_cw_m is None
    assert p.encode(old) == _V1_STATE


def test_tug_state_v3_carries_gap_hints_in_the_v2_layout_and_v2_is_still_written_without_them() -> None:
    m = _state(phase=Phase.ATTACHED, attached=True, relay_ccw_m=3.25, hint_cw_m=30.5)
    expected = bytes([3]) + _V1_STATE[1:-1] + bytes([0x01 | 0x02 | 0x10]) + struct.pack("<2d", 3.25, 30.5)
    assert p.encode(m) == expected and p.decode("tug-state", expected) == m
    hints = p.decode("tug-state", bytes([3]) + _V1_STATE[1:-1] + bytes([0x01 | 0x08 | 0x10]) + struct.pack("<2d", 1.0, 2.0))
    assert (hints.relay_ccw_m, hints.relay_cw_m, hints.hint_ccw_m, hints.hint_cw_m) == (None, None, 1.0, 2.0)
    v2 = _state(phase=Phase.ATTACHED, attached=True, relay_ccw_m=3.25)
    assert p.encode(v2)[0] == 2  # nothing hinted: the v2 bytes, as before
    both = bytes([3]) + _V1_STATE[1:-1] + bytes([0x01 | 0x02 | 0x08]) + struct.pack("<2d", 1.0, 0.0)
    assert _reason("tug-state", both) == "enum"  # a point and a hint on one side
    assert _reason("tug-state", bytes([2]) + both[1:]) == "enum"  # v2 has no hint bits
    with pytest.raises(ValueError, match="hint_ccw_m"):
        _state(relay_ccw_m=1.0, hint_ccw_m=2.0)
    with pytest.raises(ValueError, match="hint_cw_m"):
        _state(hint_cw_m=-1.0)


def test_encodings_are_named_per_kind() -> None:
    assert p.encoding_name("tug-state") == "application/x-tugswarm-tug-state;v3"
    assert p.encoding_name("barge-pose") == "application/x-tugswarm-barge-pose;v1"
    with pytest.raises(ValueError, match="kind"):
        p.encoding_name("nope")


# ------------------------------------------------------------------ rejections


def _reason(kind: str, data: bytes) -> str:
    with pytest.raises(DecodeError) as info:
        p.decode(kind, data)
    assert info.value.kind == kind
    return info.value.reason


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_wrong_version_truncation_and_trailing_bytes(msg) -> None:
    kind, data = p.kind_of(msg), p.encode(msg)
    assert _reason(kind, bytes([p.KIND_VERSIONS[kind] + 1]) + data[1:]) == "version"
    assert _reason(kind, bytes([0]) + data[1:]) == "version"
    if kind == "tug-state":  # the other known version's layout has another length
        assert _reason(kind, bytes([1 if data[0] > 1 else 2]) + data[1:]) == "length"
    assert _reason(kind, b"") == "length"
    for n in range(1, len(data)):
        assert _reason(kind, data[:n]) in ("length", "id")  # a cut string length can look like an id
    assert _reason(kind, data + b"\x00") == "length"


@pytest.mark.parametrize("offset", [21, 29, 37, 45, 49, 53, 57, 61, 65])
def test_nan_and_inf_in_any_float_field(offset: int) -> None:
    data = bytearray(p.encode(_state()))
    width = 8 if offset < 45 else 4
    for bad in (math.nan, math.inf, -math.inf):
        data[offset : offset + width] = struct.pack("<d" if width == 8 else "<f", bad)
        assert _reason("tug-state", bytes(data)) == "nan"


@pytest.mark.parametrize("offset", [71, 79])
def test_nan_and_inf_in_the_relay_fields(offset: int) -> None:
    data = bytearray(p.encode(_state(relay_ccw_m=1.0, relay_cw_m=2.0)))
    for bad in (math.nan, math.inf, -math.inf):
        data[offset : offset + 8] = struct.pack("<d", bad)
        assert _reason("tug-state", bytes(data)) == "nan"


def test_relay_flags_and_values_must_agree() -> None:
    one = bytearray(p.encode(_state(relay_ccw_m=1.0)))
    assert _reason("tug-state", bytes(one[:70]) + bytes([0x08]) + bytes(one[71:])) == "enum"  # a v3 bit in v2
    assert _reason("tug-state", bytes([3]) + bytes(one[1:70]) + bytes([0x20]) + bytes(one[71:])) == "enum"  # unknown
    one[79:87] = struct.pack("<d", 0.5)  # a value where the cw flag is clear
    assert _reason("tug-state", bytes(one)) == "range"
    neg = bytearray(p.encode(_state(relay_cw_m=1.0)))
    neg[79:87] = struct.pack("<d", -1.0)  # an arc coordinate is >= 0
    assert _reason("tug-state", bytes(neg)) == "range"
    v1 = p.encode(_state())
    assert _reason("tug-state", v1[:70] + bytes([0x03])) == "enum"  # v1 has no relay bits
    with pytest.raises(ValueError, match="relay_ccw_m"):
        _state(relay_ccw_m=math.nan)
    with pytest.raises(ValueError, match="relay_cw_m"):
        _state(relay_cw_m=-0.5)


def test_bad_enums_ids_and_ranges() -> None:
    data = bytearray(p.encode(_state()))
    assert _reason("tug-state", bytes(data[:69]) + bytes([99, 0])) == "enum"  # phase
    assert _reason("tug-state", bytes(data[:70]) + bytes([2])) == "enum"  # unknown flag bit
    for bad_id in (b"", b"tug/1", b"tug\xff", b"t\x00g"):
        raw = bytes(data)
        raw = raw[:1] + bad_id.ljust(16, b"\x00") + raw[17:]
        assert _reason("tug-state", raw) == "id"
    far = p.encode(_state(x_m=1e5))
    assert _reason("tug-state", far.replace(struct.pack("<d", 1e5), struct.pack("<d", 1e7))) == "range"
    not_psd = bytearray(p.encode(_state()))
    not_psd[57:61] = struct.pack("<f", 1.0)  # |cov_xy| > sqrt(xx * yy)
    assert _reason("tug-state", bytes(not_psd)) == "range"
    cmd = bytearray(p.encode(SAMPLES[6]))
    cmd[1] = 9
    assert _reason("fleet-cmd", bytes(cmd)) == "enum"
    status = bytearray(p.encode(SAMPLES[4]))
    status[30:32] = struct.pack("<H", 0x8000)
    assert _reason("tug-status", bytes(status)) == "enum"
    clock = p.encode(SimClock(seq=1, sim_time_s=1.0, speed_factor=1.0))
    assert _reason("sim-clock", clock[:13] + struct.pack("<d", -1.0)) == "range"


def test_values_cannot_be_built_invalid() -> None:
    with pytest.raises(ValueError, match="tug_id"):
        _state(tug_id="a/b")
    with pytest.raises(ValueError, match="x_m"):
        _state(x_m=math.nan)
    with pytest.raises(ValueError, match="phase|Phase"):
        _state(phase=42)
    with pytest.raises(ValueError, match="reason"):
        TugStatus(tug_id="t", seq=0, t=0.0, phase=0, health=0, reason="x" * 65, dropped=0, rejected=0, stale=0,
                  version="1")
    with pytest.raises(ValueError, match="does not fit"):
        p.encode(_state(cov_xx_m2=1e300, cov_yy_m2=1e300))
    with pytest.raises(TypeError):
        p.encode("state")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="kind"):
        p.decode("nope", b"\x01")


# ------------------------------------------------------------------ properties

_ids = st.text(alphabet="abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_", min_size=1, max_size=16)


def _f32(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, width=32, allow_nan=False)


_f64 = st.floats(-1e5, 1e5, allow_nan=False)


def _to_f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


@st.composite
def _tug_states(draw) -> TugState:
    xx, yy = draw(_f32(0, 1e4)), draw(_f32(0, 1e4))
    xy = _to_f32(draw(st.floats(-0.99, 0.99)) * math.sqrt(xx * yy))
    return TugState(tug_id=draw(_ids), seq=draw(st.integers(0, 2**32 - 1)), t=draw(_f64), x_m=draw(_f64),
                    y_m=draw(_f64), vx_mps=draw(_f32(-50, 50)), vy_mps=draw(_f32(-50, 50)), cov_xx_m2=xx,
                    cov_xy_m2=xy, cov_yy_m2=yy, yaw_rad=draw(_f32(-10, 10)), phase=draw(st.sampled_from(Phase)),
                    attached=draw(st.booleans()), relay_ccw_m=(ccw := draw(st.none() | st.floats(0, 1e3))),
                    relay_cw_m=(cw := draw(st.none() | st.floats(0, 1e3))),
                    hint_ccw_m=draw(st.none() | st.floats(0, 1e3)) if ccw is None else None,
                    hint_cw_m=draw(st.none() | st.floats(0, 1e3)) if cw is None else None)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(_tug_states())
def test_tug_state_round_trips_exactly_for_float32_values(msg: TugState) -> None:
    assert p.decode("tug-state", p.encode(msg)) == msg


@settings(derandomize=True, max_examples=200, deadline=None)
@given(st.sampled_from(sorted(p.KINDS.values())), st.binary(max_size=200))
def test_any_bytes_decode_or_raise_decode_error(kind: str, data: bytes) -> None:
    try:
        p.decode(kind, data)
    except DecodeError:
        pass


@settings(derandomize=True, max_examples=200, deadline=None)
@given(st.sampled_from(SAMPLES), st.data())
def test_corrupted_valid_payloads_decode_or_raise_decode_error(msg, data) -> None:
    raw = bytearray(p.encode(msg))
    i = data.draw(st.integers(0, len(raw) - 1))
    raw[i] = data.draw(st.integers(0, 255))
    try:
        out = p.decode(p.kind_of(msg), bytes(raw))
    except DecodeError:
        return
    assert p.decode(p.kind_of(msg), p.encode(out)) == out  # whatever decoded is itself valid


# ------------------------------------------------------------------ key space


def test_keys() -> None:
    assert p.tug_state_key("demo", "tug1") == "tugswarm/demo/tug/tug1/state"
    assert p.tug_status_key("demo", "tug1") == "tugswarm/demo/tug/tug1/status"
    assert p.tug_key_pattern("demo") == "tugswarm/demo/tug/*/state"
    assert p.barge_pose_key("demo") == "tugswarm/demo/barge/pose"
    assert (p.cmd_key("d"), p.clock_key("d"), p.truth_key("d")) == ("tugswarm/d/cmd", "tugswarm/d/clock",
                                                                     "tugswarm/d/sitl/truth")
    assert p.alive_key("demo", "tug", "tug1") == "tugswarm/demo/alive/tug/tug1"
    assert p.alive_pattern("demo") == "tugswarm/demo/alive/*/*"
    assert p.parse_tug_key("tugswarm/demo/tug/tug1/state") == ("demo", "tug1", "state")
    assert p.parse_tug_key("tugswarm/demo/barge/pose") is None
    assert p.parse_alive_key("tugswarm/demo/alive/tug/tug1") == ("demo", "tug", "tug1")
    with pytest.raises(ValueError, match="tug_id"):
        p.tug_state_key("demo", "*")
    with pytest.raises(ValueError, match="fleet"):
        p.cmd_key("a/b")
