"""Fuzz invariant of MavlinkSession.receive (the h11 afl harness, as a seeded hypothesis property).

Whatever bytes arrive, whole or one byte at a time: the session returns valid events or counts a
drop/rejection, and never raises. Both feedings give the same events.
"""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from tugswarm.codec.mavlink import MavlinkSession
from tugswarm.core import vehicle as v

ml = mavutil.mavlink
SYS = 9
EVENT_TYPES = v.VehicleEvent.__args__  # type: ignore[attr-defined]


def _feed_whole(data: bytes) -> tuple[list, dict]:
    s = MavlinkSession(vehicle_sysid=SYS)
    return s.receive(data, 1.0), s.counters


def _feed_bytewise(data: bytes) -> tuple[list, dict]:
    s = MavlinkSession(vehicle_sysid=SYS)
    events = []
    for i in range(len(data)):
        events.extend(s.receive(data[i : i + 1], 1.0))
    return events, s.counters


def _check(events: list, counters: dict) -> None:
    assert counters["internal_error"] == 0
    for e in events:
        assert isinstance(e, EVENT_TYPES)
        for name in e.__slots__:
            value = getattr(e, name)
            if isinstance(value, float):
                assert math.isfinite(value), (e, name)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(st.binary(max_size=600))
def test_any_bytes_never_raise(data: bytes) -> None:
    whole, c1 = _feed_whole(data)
    bytewise, c2 = _feed_bytewise(data)
    _check(whole, c1)
    _check(bytewise, c2)
    assert whole == bytewise


def _i(bits: int, signed: bool = False) -> st.SearchStrategy[int]:
    return st.integers(-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if signed else st.integers(0, 2**bits - 1)


_F = st.floats(width=32, allow_nan=True, allow_infinity=True)


def _frames() -> st.SearchStrategy[bytes]:
    """Real frames from the vehicle with arbitrary field values (NaN, inf, out of range), or junk."""
    mav = ml.MAVLink(None, srcSystem=SYS, srcComponent=1)
    makers = [
        st.builds(mav.heartbeat_encode, _i(8), _i(8), _i(8), _i(32), _i(8)),
        st.builds(mav.global_position_int_encode, _i(32), _i(32, True), _i(32, True), _i(32, True),
                  _i(32, True), _i(16, True), _i(16, True), _i(16, True), _i(16)),
        st.builds(mav.gps_raw_int_encode, _i(64), _i(8), _i(32, True), _i(32, True), _i(32, True), _i(16),
                  _i(16), _i(16), _i(16), _i(8), _i(32, True), _i(32), _i(32), _i(32), _i(32), _i(16)),
        st.builds(mav.attitude_encode, _i(32), _F, _F, _F, _F, _F, _F),
        st.builds(mav.sys_status_encode, _i(32), _i(32), _i(32), _i(16), _i(16), _i(16, True), _i(8, True),
                  _i(16), _i(16), _i(16), _i(16), _i(16), _i(16)),
        st.builds(mav.ekf_status_report_encode, _i(16), _F, _F, _F, _F, _F),
        st.builds(mav.system_time_encode, _i(64), _i(32)),
        st.builds(mav.command_ack_encode, _i(16), _i(8), _i(8), _i(32, True), _i(8), _i(8)),
        st.builds(mav.statustext_encode, _i(8), st.binary(max_size=50), _i(16), _i(8)),
        st.builds(mav.named_value_int_encode, _i(32), st.sampled_from([b"TS_ATTACH", b"X", b""]), _i(32, True)),
    ]
    frame = st.one_of(makers).map(lambda m: m.pack(mav))
    return st.one_of(frame, frame.map(lambda b: b[: len(b) // 2]), st.binary(max_size=20))


@settings(derandomize=True, max_examples=200, deadline=None)
@given(st.lists(_frames(), max_size=12))
def test_real_frames_with_arbitrary_values_give_valid_events_or_counts(parts: list[bytes]) -> None:
    data = b"".join(parts)
    whole, c1 = _feed_whole(data)
    bytewise, c2 = _feed_bytewise(data)
    _check(whole, c1)
    _check(bytewise, c2)
    assert whole == bytewise
    # Every parsed frame is accounted for: dropped before decoding, or a message from the vehicle
    # that became an event, was ignored, rejected, or not addressed to us.
    pre = sum(c1[k] for k in ("bad_crc", "malformed", "unknown_msgid", "other_sysid", "other_compid", "own_echo"))
    assert c1["frames"] == pre + c1["messages"]
    assert c1["messages"] >= c1["ignored"] + c1["rejected"] + c1["not_for_us"]
