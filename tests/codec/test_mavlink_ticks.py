"""MavlinkSession.on_tick: our heartbeat, link liveness, stream requests and their fallbacks."""

from __future__ import annotations

from pymavlink import mavutil

from tugswarm.codec.mavlink import DEFAULT_STREAMS, STREAM_GROUP, MavlinkSession

ml = mavutil.mavlink
SYS = 4
GPI = ml.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
ATT = ml.MAVLINK_MSG_ID_ATTITUDE


class Vehicle:
    def __init__(self) -> None:
        self.out = bytearray()
        self.mav = ml.MAVLink(self, srcSystem=SYS, srcComponent=1)
        self.rx = ml.MAVLink(None)
        self.rx.robust_parsing = True

    def write(self, data: bytes) -> None:
        self.out += data

    def take(self) -> bytes:
        data, self.out = bytes(self.out), bytearray()
        return data

    def parse(self, frames: list[bytes]) -> list:
        return [m for f in frames for m in self.rx.parse_buffer(f) or []]


def _kinds(msgs: list) -> list[tuple]:
    out = []
    for m in msgs:
        if m.get_type() == "COMMAND_LONG":
            out.append(("interval", int(m.param1), int(m.param2)))
        elif m.get_type() == "REQUEST_DATA_STREAM":
            out.append(("stream", m.req_stream_id, m.req_message_rate))
        else:
            out.append((m.get_type(),))
    return out


def test_heartbeat_at_1hz_whatever_the_tick_rate() -> None:
    s = MavlinkSession(vehicle_sysid=SYS)
    veh = Vehicle()
    beats = 0
    for i in range(101):  # 10 s of 10 Hz ticks
        for m in veh.parse(s.on_tick(i * 0.1)):
            assert m.get_type() == "HEARTBEAT" and (m.type, m.autopilot) == (18, 8)
            assert (m.get_srcSystem(), m.get_srcComponent()) == (SYS, 191)
            beats += 1
    assert beats == 11  # t = 0, 1, ..., 10


def test_no_stream_requests_before_the_vehicle_is_heard() -> None:
    s = MavlinkSession(vehicle_sysid=SYS)
    veh = Vehicle()
    assert all(k == ("HEARTBEAT",) for k in _kinds(veh.parse(s.on_tick(0.0) + s.on_tick(5.0))))
    assert not s.link_alive(5.0)


def test_streams_requested_on_link_and_only_missing_ones_again() -> None:
    s = MavlinkSession(vehicle_sysid=SYS, stream_check_s=3.0)
    veh = Vehicle()
    s.on_tick(0.0)
    veh.mav.heartbeat_send(11, 3, 1, 4, 3)
    s.receive(veh.take(), 0.5)
    first = _kinds(veh.parse(s.on_tick(0.6)))
    assert sorted(k for k in first if k[0] == "interval") == sorted(
        ("interval", mid, round(1e6 / rate)) for mid, rate in DEFAULT_STREAMS.items()
    )
    # Everything but ATTITUDE arrives at its rate for 3 s; heartbeats keep the link up.
    for step in range(30):
        t = 0.6 + 0.1 * step
        if step % 10 == 0:
            veh.mav.heartbeat_send(11, 3, 1, 4, 3)
        veh.mav.global_position_int_send(0, 1, 1, 0, 0, 0, 0, 0, 0)
        if step % 2 == 0:
            veh.mav.gps_raw_int_send(0, 3, 1, 1, 0, 0, 0, 0, 0, 0)
        if step % 10 == 0:
            veh.mav.sys_status_send(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
            veh.mav.system_time_send(0, 0)
            veh.mav.ekf_status_report_send(0, 0, 0, 0, 0, 0)
        s.receive(veh.take(), t)
    second = _kinds(veh.parse(s.on_tick(3.6)))
    assert [k for k in second if k[0] != "HEARTBEAT"] == [("interval", ATT, 100000)]
    assert s.stream_attempts[ATT] == 2 and s.stream_attempts[GPI] == 0


def test_falls_back_to_request_data_stream_after_repeated_misses() -> None:
    s = MavlinkSession(vehicle_sysid=SYS, streams={GPI: 10.0}, stream_check_s=2.0, link_timeout_s=30.0)
    veh = Vehicle()
    veh.mav.heartbeat_send(11, 3, 1, 4, 3)
    s.receive(veh.take(), 0.0)
    rounds = [[k for k in _kinds(veh.parse(s.on_tick(t))) if k[0] != "HEARTBEAT"] for t in (0.0, 2.0, 4.0)]
    assert rounds[0] == rounds[1] == [("interval", GPI, 100000)]
    assert rounds[2] == [("interval", GPI, 100000), ("stream", STREAM_GROUP[GPI], 10)]


def test_refused_interval_switches_to_data_streams_at_once() -> None:
    s = MavlinkSession(vehicle_sysid=SYS, streams={ATT: 4.0}, stream_check_s=2.0, link_timeout_s=30.0)
    veh = Vehicle()
    veh.mav.heartbeat_send(11, 3, 1, 4, 3)
    s.receive(veh.take(), 0.0)
    s.on_tick(0.0)
    veh.mav.command_ack_send(511, ml.MAV_RESULT_UNSUPPORTED, 0, 0, SYS, 191)
    (ack,) = s.receive(veh.take(), 0.1)
    assert ack.command == 511 and not ack.accepted
    kinds = [k for k in _kinds(veh.parse(s.on_tick(2.0))) if k[0] != "HEARTBEAT"]
    assert kinds == [("interval", ATT, 250000), ("stream", 10, 4)]


def test_link_loss_and_reconnect_re_requests_immediately() -> None:
    s = MavlinkSession(vehicle_sysid=SYS, streams={GPI: 1.0}, stream_check_s=100.0, link_timeout_s=3.0)
    veh = Vehicle()
    veh.mav.heartbeat_send(11, 3, 1, 4, 3)
    s.receive(veh.take(), 0.0)
    assert len(s.on_tick(0.0)) == 2  # heartbeat + one interval request
    assert s.link_alive(3.0) and not s.link_alive(3.01)
    assert len(s.on_tick(5.0)) == 1  # link lost: only our heartbeat
    veh.mav.heartbeat_send(11, 3, 1, 4, 3)  # the vehicle rebooted and is back
    s.receive(veh.take(), 9.0)
    kinds = _kinds(veh.parse(s.on_tick(9.5)))
    assert ("interval", GPI, 1000000) in kinds
