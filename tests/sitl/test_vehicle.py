"""The vehicle's MAVLink side, in memory: every message decoded by pymavlink's own parser, streams,
commands and their acks, the parameter and mission protocols, routing, and garbage in.

The autopilot sits still at a known place (its AHRS is fed a fixed GPS fix and heading), so the
expected latitude/longitude come straight from pymap3d.
"""

from __future__ import annotations

import math
import os
import struct

os.environ.setdefault("MAVLINK20", "1")

import pymap3d  # noqa: E402
import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from sitl.ahrs import Ahrs  # noqa: E402
from sitl.autopilot import Autopilot, Mode  # noqa: E402
from sitl.params import AutopilotParams, ParamTable  # noqa: E402
from sitl.telemetry import CAPABILITIES, FLIGHT_SW_VERSION, Geo  # noqa: E402
from sitl.vehicle import Vehicle  # noqa: E402
from tugswarm.core.frames import GeoOrigin  # noqa: E402

ORIGIN = GeoOrigin(38.98290, -76.48410, 0.0)
GCS = ("127.0.0.1", 40001)
DAEMON = ("127.0.0.1", 40002)
DT = 0.02


class Link:
    """One vehicle and scripted clients exchanging bytes in memory."""

    def __init__(self, sysid: int = 7, tracker: bool = False, at_xy: tuple[float, float] = (3.0, 4.0),
                 yaw_enu: float = math.pi / 2, client_timeout_s: float = 60.0) -> None:
        self.ap = Autopilot(ParamTable(AutopilotParams(sysid=sysid)), tracker=tracker)
        self.ahrs = Ahrs()
        self.v = Vehicle(self.ap, self.ahrs, Geo(ORIGIN), client_timeout_s=client_timeout_s, unix_epoch_s=1.7e9)
        self.xy = at_xy
        self.yaw = yaw_enu
        self.t = 0.0
        self.enc = {GCS: _encoder(255, 190), DAEMON: _encoder(sysid, 191)}
        self.dec = {GCS: _decoder(), DAEMON: _decoder()}
        self.inbox: dict[tuple[str, int], list[mavlink2.MAVLink_message]] = {GCS: [], DAEMON: []}

    def send(self, msg_name: str, *args, client=GCS) -> None:
        msg = getattr(self.enc[client], msg_name + "_encode")(*args)
        self.v.receive(bytes(msg.pack(self.enc[client])), client, self.t)
        self.enc[client].seq = (self.enc[client].seq + 1) % 256
        self._collect()

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / DT)):
            self.ahrs.update_gps(self.t, self.xy[0], self.xy[1], 0.0, 0.0, 0.02)
            self.ahrs.update_compass(self.t, self.yaw, 0.0)
            self.ap.update_nav(self.ahrs.nav(self.t))
            self.ap.step(self.t, DT)
            self._collect()
            self.t += DT

    def _collect(self) -> None:
        for key, data in self.v.poll(self.t):
            msgs = self.dec[key].parse_buffer(data) or []
            assert all(m.get_type() != "BAD_DATA" for m in msgs), msgs
            self.inbox[key].extend(msgs)

    def got(self, kind: str, client=GCS) -> list[mavlink2.MAVLink_message]:
        return [m for m in self.inbox[client] if m.get_type() == kind]

    def clear(self) -> None:
        for box in self.inbox.values():
            box.clear()

    def booted(self) -> Link:
        self.send("heartbeat", 6, 8, 0, 0, 0)
        self.send("heartbeat", 18, 8, 0, 0, 0, client=DAEMON)
        self.run(2.0)
        return self


def _encoder(sysid: int, compid: int) -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def _decoder() -> mavlink2.MAVLink:
    dec = mavlink2.MAVLink(None)
    dec.robust_parsing = True
    return dec


def _latlon_e7(x: float, y: float) -> tuple[int, int]:
    lat, lon, _ = pymap3d.enu2geodetic(x, y, 0.0, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
    return round(lat * 1e7), round(lon * 1e7)


def _long(link: Link, command: int, *params: float, target=(7, 1), client=GCS) -> None:
    p = list(params) + [0.0] * (7 - len(params))
    link.send("command_long", target[0], target[1], command, 0, *p, client=client)


# ------------------------------------------------------------------ telemetry contents
def test_default_streams_decode_with_the_fields_ardupilot_fills() -> None:
    link = Link().booted()
    link.clear()
    link.run(3.0)
    hb = link.got("HEARTBEAT")[-1]
    assert (hb.type, hb.autopilot, hb.base_mode, hb.custom_mode, hb.system_status) == (11, 3, 1, 4, 3)
    assert hb.get_srcSystem() == 7 and hb.get_srcComponent() == 1
    lat, lon = _latlon_e7(3.0, 4.0)
    gpi = link.got("GLOBAL_POSITION_INT")[-1]
    assert (gpi.lat, gpi.lon, gpi.hdg, gpi.vx, gpi.vy) == (lat, lon, 0, 0, 0)  # ENU yaw pi/2 = north
    raw = link.got("GPS_RAW_INT")[-1]
    assert (raw.fix_type, raw.lat, raw.lon, raw.h_acc) == (3, lat, lon, 20)
    att = link.got("ATTITUDE")[-1]
    assert att.yaw == pytest.approx(0.0, abs=1e-6) and att.roll == 0.0
    lpn = link.got("LOCAL_POSITION_NED")[-1]
    assert (lpn.x, lpn.y) == pytest.approx((0.0, 0.0), abs=1e-9)  # at the EKF origin (first fix)
    sys_status = link.got("SYS_STATUS")[-1]
    for bit in (32, 0x200000, 0x10000000):  # GPS, AHRS, PREARM_CHECK
        assert sys_status.onboard_control_sensors_present & bit and sys_status.onboard_control_sensors_health & bit
    assert link.got("EKF_STATUS_REPORT")[-1].flags == 0x37F
    assert link.got("VFR_HUD")[-1].heading == 0
    system_time = link.got("SYSTEM_TIME")[-1]  # sim time 0 = boot = Unix 1.7e9 here
    assert system_time.time_unix_usec - 1.7e15 == pytest.approx(system_time.time_boot_ms * 1000, abs=1)
    assert link.got("NAMED_VALUE_INT")[-1].name == "TS_ATTACH"
    servo = link.got("SERVO_OUTPUT_RAW")[-1]
    assert (servo.servo1_raw, servo.servo3_raw) == (1500, 1500)  # disarmed: trim
    assert not link.got("NAV_CONTROLLER_OUTPUT") and not link.got("POSITION_TARGET_GLOBAL_INT")  # HOLD
    assert not link.got("HOME_POSITION")  # only on request or when home changes


def test_rover_default_rates_are_one_hertz_groups_heartbeat_and_2hz_attach() -> None:
    link = Link().booted()
    link.clear()
    link.run(10.0)
    for kind in ("HEARTBEAT", "SYS_STATUS", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD",
                 "EKF_STATUS_REPORT", "SYSTEM_TIME"):
        assert len(link.got(kind)) in (10, 11), kind
    assert len(link.got("NAMED_VALUE_INT")) in (20, 21)


def test_before_boot_and_fix_no_local_position_and_ekf_reports_no_gps() -> None:
    link = Link()
    link.send("heartbeat", 6, 8, 0, 0, 0)
    link.ahrs.update_compass(0.0, link.yaw, 0.0)
    link.ap.update_nav(None)  # type: ignore[arg-type]
    for _ in range(40):
        link.ap.step(link.t, DT)
        link._collect()
        link.t += DT
    assert link.got("HEARTBEAT")[0].custom_mode == Mode.INITIALISING
    assert not link.got("LOCAL_POSITION_NED") and not link.got("SYS_STATUS")
    assert link.got("EKF_STATUS_REPORT")[-1].flags == 0x81
    assert link.got("GPS_RAW_INT")[-1].fix_type == 1


def test_home_origin_and_autopilot_version_on_request() -> None:
    link = Link().booted()
    link.clear()
    _long(link, 512, 148)
    _long(link, 512, 242)
    _long(link, 512, 49)
    _long(link, 512, 9999)
    link.run(0.1)
    assert [a.result for a in link.got("COMMAND_ACK")] == [0, 0, 0, 4]
    version = link.got("AUTOPILOT_VERSION")[0]
    assert version.flight_sw_version == FLIGHT_SW_VERSION == 0x040602FF
    assert version.capabilities == CAPABILITIES and not version.capabilities & 32  # no FTP
    lat, lon = _latlon_e7(3.0, 4.0)
    assert (link.got("HOME_POSITION")[0].latitude, link.got("HOME_POSITION")[0].longitude) == (lat, lon)
    assert (link.got("GPS_GLOBAL_ORIGIN")[0].latitude, link.got("GPS_GLOBAL_ORIGIN")[0].longitude) == (lat, lon)
    link.clear()
    _long(link, 410)  # MAV_CMD_GET_HOME_POSITION: both messages
    link.run(0.1)
    assert link.got("COMMAND_ACK")[0].result == 0 and link.got("HOME_POSITION") and link.got("GPS_GLOBAL_ORIGIN")


def test_home_follows_a_drifting_disarmed_boat_but_the_ekf_origin_stays() -> None:
    link = Link().booted()
    link.clear()
    link.xy = (3.0, 5.0)  # 1 m north
    link.run(2.0)
    home = link.got("HOME_POSITION")[-1]
    assert (home.latitude, home.longitude) == _latlon_e7(3.0, 5.0)
    assert (home.x, home.y) == pytest.approx((1.0, 0.0), abs=1e-6)  # NED from the unchanged EKF origin
    assert link.got("LOCAL_POSITION_NED")[-1].x == pytest.approx(1.0, abs=1e-6)


def test_guided_feedback_and_the_remaining_messages_decode() -> None:
    link = Link().booted()
    link.send("set_mode", 7, 1, Mode.GUIDED)  # a boat enters GUIDED in loiter, here (3, 4)
    link.clear()
    link.run(1.1)
    target = link.got("POSITION_TARGET_GLOBAL_INT")[-1]
    assert (target.lat_int, target.lon_int, target.coordinate_frame, target.type_mask) == (*_latlon_e7(3.0, 4.0), 0,
                                                                                        0xFDF8)
    nav = link.got("NAV_CONTROLLER_OUTPUT")[-1]
    assert (nav.wp_dist, nav.nav_bearing) == (0, 0)  # at the loiter point, heading north
    link.send("set_position_target_global_int", 0, 7, 1, 5, 3580, *_latlon_e7(3.0, 4.0), 0, 0, 0, 0, 0, 0, 0, 0, 0)
    link.run(0.1)  # a position target where the boat already is: reached at once
    assert [m.seq for m in link.got("MISSION_ITEM_REACHED")] == [0]
    _long(link, 512, 245)
    link.send("timesync", 0, 12345)
    link.send("mission_request", 7, 1, 0, 0)
    link.run(0.1)
    assert link.got("EXTENDED_SYS_STATE")[-1].landed_state == 0
    sync = link.got("TIMESYNC")[-1]
    assert sync.ts1 == 12345 and 0 < link.t * 1e9 - sync.tc1 <= 0.2e9  # our sim time when it answered
    item = link.got("MISSION_ITEM")[-1]
    assert (item.seq, item.x, item.y) == (0, pytest.approx(_latlon_e7(3.0, 4.0)[0] * 1e-7),
                                          pytest.approx(_latlon_e7(3.0, 4.0)[1] * 1e-7))


# ------------------------------------------------------------------ streams
def test_request_data_stream_and_message_interval_change_rates() -> None:
    link = Link().booted()
    link.send("request_data_stream", 7, 1, 6, 5, 1)  # POSITION at 5 Hz
    link.clear()
    link.run(4.0)
    assert len(link.got("GLOBAL_POSITION_INT")) in (19, 20, 21)
    assert link.ap.params.get("SR0_POSITION") == 5.0  # set in RAM, like ArduPilot
    _long(link, 511, 33, 100_000)  # 10 Hz
    _long(link, 511, 30, -1)  # ATTITUDE off
    link.clear()
    link.run(4.0)
    assert len(link.got("GLOBAL_POSITION_INT")) in (39, 40, 41)
    assert not link.got("ATTITUDE")
    _long(link, 510, 33)
    msg_interval = link.got("MESSAGE_INTERVAL")[-1]
    assert (msg_interval.message_id, msg_interval.interval_us) == (33, 100_000)
    _long(link, 510, 30)
    assert link.got("MESSAGE_INTERVAL")[-1].interval_us == -1
    link.send("request_data_stream", 7, 1, 10, 2, 1)  # EXTRA1 re-initialises ATTITUDE at 2 Hz
    link.clear()
    link.run(3.0)
    assert len(link.got("ATTITUDE")) in (5, 6, 7)
    link.send("request_data_stream", 7, 1, 0, 0, 0)  # everything off except HEARTBEAT
    link.clear()
    link.run(3.0)
    kinds = {m.get_type() for m in link.inbox[GCS]}
    assert kinds == {"HEARTBEAT", "NAMED_VALUE_INT"}


def test_set_message_interval_rules() -> None:
    link = Link().booted()
    link.clear()
    _long(link, 511, 33, 100_000, 1.0)  # param3 must be 0
    _long(link, 511, 33, -2)
    _long(link, 511, 12345, 100_000)  # unknown message
    _long(link, 511, 85, 100_000)  # POSITION_TARGET_LOCAL_NED: accepted, never sent
    _long(link, 511, 33, 0)  # back to default
    assert [a.result for a in link.got("COMMAND_ACK")] == [2, 2, 2, 0, 0]
    link.clear()
    link.run(3.0)
    assert not link.got("POSITION_TARGET_LOCAL_NED")
    assert len(link.got("GLOBAL_POSITION_INT")) in (2, 3, 4)


# ------------------------------------------------------------------ commands
def test_one_ack_per_command_addressed_to_the_sender() -> None:
    link = Link().booted()
    link.clear()
    _long(link, 176, 1, Mode.GUIDED, client=DAEMON)
    _long(link, 31337, client=DAEMON)  # unknown
    link.send("command_int", 7, 1, 0, 176, 0, 0, 129, Mode.HOLD, 0, 0, 0, 0, 0)  # MAVSDK's base_mode
    acks_daemon = link.got("COMMAND_ACK", DAEMON)
    acks_gcs = link.got("COMMAND_ACK", GCS)
    assert [(a.command, a.result, a.target_system, a.target_component) for a in acks_daemon] == [
        (176, 0, 7, 191), (31337, 3, 7, 191)]
    assert [(a.command, a.result, a.target_system, a.target_component) for a in acks_gcs] == [(176, 0, 255, 190)]
    assert link.ap.mode == Mode.HOLD


def test_do_set_mode_checks_only_the_custom_mode_bit() -> None:
    link = Link().booted()
    link.clear()
    _long(link, 176, 0, Mode.GUIDED)
    _long(link, 176, 1, 99)
    _long(link, 176, 217, Mode.GUIDED)  # other bits are ignored
    assert [a.result for a in link.got("COMMAND_ACK")] == [2, 4, 0]
    link.run(1.1)
    hb = link.got("HEARTBEAT")[-1]
    assert (hb.custom_mode, hb.base_mode, hb.system_status) == (15, 9, 4)


def test_set_mode_message_changes_mode_without_an_ack() -> None:
    link = Link().booted()
    link.clear()
    link.send("set_mode", 7, 1, Mode.LOITER)
    link.run(1.1)
    assert not link.got("COMMAND_ACK")
    assert link.got("HEARTBEAT")[-1].custom_mode == Mode.LOITER


def test_arming_over_mavlink_with_force_values_and_prearm_text() -> None:
    link = Link().booted()
    link.send("set_mode", 7, 1, Mode.RTL)
    link.clear()
    _long(link, 400, 1)
    link.run(0.1)
    assert link.got("COMMAND_ACK")[-1].result == 4
    assert "PreArm: Mode not armable" in [s.text for s in link.got("STATUSTEXT")]
    _long(link, 400, 1, 2989)
    assert link.got("COMMAND_ACK")[-1].result == 0 and link.ap.armed
    link.run(1.1)
    assert link.got("HEARTBEAT")[-1].base_mode & 128
    _long(link, 400, 0, 21196)
    _long(link, 400, 2)
    assert [a.result for a in link.got("COMMAND_ACK")][-2:] == [0, 3]
    assert not link.ap.armed


def test_commands_for_other_systems_or_components_are_dropped_and_counted() -> None:
    link = Link().booted()
    link.clear()
    _long(link, 400, 1, target=(8, 1))
    _long(link, 400, 1, target=(7, 5))
    _long(link, 400, 1, target=(0, 0))  # broadcast is for us
    assert [a.result for a in link.got("COMMAND_ACK")] == [0]
    assert link.v.counters.rx_other_target == 2


# ------------------------------------------------------------------ parameters and missions
def test_parameter_list_read_and_set() -> None:
    link = Link().booted()
    link.clear()
    link.send("param_request_list", 7, 1)
    link.run(0.5)
    texts = [s.text for s in link.got("STATUSTEXT")]
    assert texts[0].startswith("ArduRover V4.6.2")
    values = link.got("PARAM_VALUE")
    count = len(link.ap.params)
    assert sorted(v.param_index for v in values) == list(range(count))
    assert {v.param_count for v in values} == {count}
    by_name = {v.param_id: v for v in values}
    assert by_name["SYSID_THISMAV"].param_value == 7 and by_name["SYSID_THISMAV"].param_type == 4
    assert by_name["FRAME_CLASS"].param_value == 2
    assert by_name["WP_SPEED"].param_value == pytest.approx(0.5)
    link.clear()
    link.send("param_request_read", 7, 1, b"WP_SPEED", -1)
    link.send("param_request_read", 7, 1, b"", 3)
    link.send("param_request_read", 7, 1, b"NO_SUCH_PARAM", -1)
    reads = link.got("PARAM_VALUE")
    # a name lookup echoes the request's index -1 (a uint16 on the wire: 65535)
    assert [(r.param_id, r.param_index) for r in reads] == [("WP_SPEED", 65535), (link.ap.params.entry(3)[0], 3)]
    link.clear()
    link.send("param_set", 7, 1, b"WP_SPEED", 0.25, 9)
    link.send("param_set", 7, 1, b"WP_SPEED", float("nan"), 9)
    link.send("param_set", 7, 1, b"NO_SUCH_PARAM", 1.0, 9)
    link.send("param_set", 7, 1, b"CRUISE_THROTTLE", 33.6, 2)
    echoes = link.got("PARAM_VALUE")
    assert [(e.param_id, round(e.param_value, 3), e.param_index) for e in echoes] == [
        ("WP_SPEED", 0.25, 65535), ("CRUISE_THROTTLE", 34.0, 65535)]
    assert link.ap.p.wp_speed_mps == pytest.approx(0.25) and link.ap.p.cruise_throttle == pytest.approx(0.34)


def test_param_set_of_a_stream_rate_changes_the_stream() -> None:
    link = Link().booted()
    link.send("param_set", 7, 1, b"SR0_EXTRA1", 4.0, 4)
    link.clear()
    link.run(2.0)
    assert len(link.got("ATTITUDE")) in (7, 8, 9)


def test_mission_protocol_minimum() -> None:
    link = Link().booted()
    link.clear()
    for mission_type in (0, 1, 2):
        link.send("mission_request_list", 7, 1, mission_type)
    counts = [(c.count, c.mission_type, c.target_system) for c in link.got("MISSION_COUNT")]
    assert counts == [(1, 0, 255), (0, 1, 255), (0, 2, 255)]
    link.send("mission_request_int", 7, 1, 0, 0)
    item = link.got("MISSION_ITEM_INT")[0]
    assert (item.seq, item.command, (item.x, item.y)) == (0, 16, _latlon_e7(3.0, 4.0))
    link.send("mission_count", 7, 1, 3, 0)
    assert link.got("MISSION_ACK")[-1].type == mavlink2.MAV_MISSION_DENIED


# ------------------------------------------------------------------ clients and robustness
def test_every_recent_client_gets_telemetry_and_a_silent_one_is_dropped() -> None:
    link = Link(client_timeout_s=5.0).booted()
    link.clear()
    link.run(3.0)
    assert link.got("HEARTBEAT", GCS) and link.got("HEARTBEAT", DAEMON)
    for _ in range(4):  # the daemon keeps talking, the GCS has gone quiet
        link.send("heartbeat", 18, 8, 0, 0, 0, client=DAEMON)
        link.run(1.5)
    link.clear()
    link.run(2.0)
    assert link.got("HEARTBEAT", DAEMON) and not link.got("HEARTBEAT", GCS)
    assert link.v.counters.clients_expired == 1


def test_datagrams_fit_the_mtu_and_every_client_gets_the_same_untargeted_bytes() -> None:
    link = Link().booted()
    link.ahrs.update_gps(link.t, 3.0, 4.0, 0.0, 0.0, 0.02)
    link.ap.update_nav(link.ahrs.nav(link.t))

    def receive(client: tuple[str, int], name: str, *args: object) -> None:  # no poll in between (Link.send polls)
        enc = link.enc[client]
        link.v.receive(bytes(getattr(enc, name + "_encode")(*args).pack(enc)), client, link.t)
        enc.seq = (enc.seq + 1) % 256

    receive(GCS, "param_request_list", 7, 1)  # banner + every PARAM_VALUE, 20 a poll, untargeted
    receive(GCS, "request_data_stream", 7, 1, 0, 50, 1)  # every group at 50 Hz: full polls
    receive(DAEMON, "command_long", 7, 1, 31337, 0, 0, 0, 0, 0, 0, 0, 0)  # an ack for the daemon alone
    for index in range(60):  # 60 more PARAM_VALUEs in the first poll: more than one datagram's worth
        receive(GCS, "param_request_read", 7, 1, b"", index)
    raw: dict[tuple[str, int], list[bytes]] = {GCS: [], DAEMON: []}
    for _ in range(5):
        link.ap.step(link.t, DT)
        for key, data in link.v.poll(link.t):
            raw[key].append(data)
        link.t += DT
    dec = {key: _decoder() for key in raw}
    msgs = {key: [m for d in data for m in dec[key].parse_buffer(d) or []] for key, data in raw.items()}
    assert all(m.get_type() != "BAD_DATA" for box in msgs.values() for m in box)
    assert [m.get_type() for m in msgs[DAEMON]].count("COMMAND_ACK") == 1
    assert "COMMAND_ACK" not in [m.get_type() for m in msgs[GCS]]
    # apart from the ack, both clients received the same packets in the same order
    daemon_rest = [m.get_msgbuf() for m in msgs[DAEMON] if m.get_type() != "COMMAND_ACK"]
    assert [m.get_msgbuf() for m in msgs[GCS]] == daemon_rest
    assert len(msgs[GCS]) > 100 and max(len(d) for d in raw[GCS]) <= 1400  # several full datagrams, none over
    # greedy packing: the first poll's datagrams are cut only when the next packet would not fit
    assert len(raw[GCS]) > 5 and all(len(d) > 1300 for d in raw[GCS][:2])


def test_garbage_bad_crc_unknown_ids_and_v1_frames_never_crash() -> None:
    link = Link().booted()
    enc = link.enc[GCS]
    good = bytearray(enc.command_long_encode(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(enc))
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    unknown = bytearray(good)
    unknown[7:10] = struct.pack("<I", 9999)[:3]  # msgid 9999 is in no dialect
    link.clear()
    junk = (b"\x00\x01garbage\xfe\xfd", bytes(bad_crc), bytes(unknown), bytes(good[:9]), b"\xfd" * 300)
    for port, data in enumerate(junk):
        link.v.receive(data, ("127.0.0.1", 50000 + port), link.t)
    link.v.receive(bytes(bad_crc) + bytes(unknown) + b"\x00junk", GCS, link.t)
    v1 = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    link.v.receive(bytes(v1.heartbeat_encode(6, 8, 0, 0, 0).pack(v1, force_mavlink1=True)), GCS, link.t)
    c = link.v.counters
    assert c.rx_bad_crc >= 1 and c.rx_unknown_msgid >= 1 and c.rx_malformed >= 1
    assert c.commands == 0  # nothing garbled was executed
    link.v.receive(bytes(good), GCS, link.t)  # the parser recovered
    link._collect()
    assert [a.result for a in link.got("COMMAND_ACK")] == [0]


@settings(derandomize=True, max_examples=150, deadline=None)
@given(st.lists(st.binary(min_size=0, max_size=120), max_size=6))
def test_any_bytes_are_absorbed(chunks: list[bytes]) -> None:
    link = Link()
    for chunk in chunks:
        link.v.receive(chunk, GCS, 0.0)
        link.v.poll(0.0)
    assert link.v.counters.rx_datagrams == len(chunks)


def test_the_barge_tracker_endpoint() -> None:
    link = Link(sysid=200, tracker=True, yaw_enu=0.0).booted()
    link.clear()
    link.run(3.0)
    kinds = {m.get_type() for m in link.inbox[GCS]}
    assert kinds == {"HEARTBEAT", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "ATTITUDE"}
    hb = link.got("HEARTBEAT")[-1]
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.base_mode, hb.system_status) == (11, 3, 4, 1, 3)
    assert link.got("GLOBAL_POSITION_INT")[-1].hdg == 9000  # ENU yaw 0 = east = compass 90 deg
    _long(link, 400, 1, 2989, target=(200, 1))
    _long(link, 176, 1, Mode.GUIDED, target=(200, 1))
    assert [a.result for a in link.got("COMMAND_ACK")] == [4, 4]
    assert not link.ap.armed and link.ap.mode == Mode.HOLD
