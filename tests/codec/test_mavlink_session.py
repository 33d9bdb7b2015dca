"""MavlinkSession: decoding against pymavlink's own encoder, drops, rejections, encoding, streams, fuzz."""

from __future__ import annotations

import math
import struct

import pytest
from pymavlink import mavutil

from tugswarm.codec.mavlink import MASK_VELOCITY, MASK_VELOCITY_YAW, MavlinkSession
from tugswarm.core import vehicle as v

ml = mavutil.mavlink  # the dialect module mavutil picked: MAVLink 2 + ardupilotmega (conftest)
SYS = 7


class FakeVehicle:
    """A vehicle-side pymavlink encoder using pymavlink's own ``send`` path (seq handled by pymavlink)."""

    def __init__(self, sysid: int = SYS, compid: int = 1) -> None:
        self.out = bytearray()
        self.mav = ml.MAVLink(self, srcSystem=sysid, srcComponent=compid)

    def write(self, data: bytes) -> None:
        self.out += data

    def take(self) -> bytes:
        data, self.out = bytes(self.out), bytearray()
        return data


def test_the_test_dialect_is_mavlink2_ardupilotmega() -> None:
    assert ml.WIRE_PROTOCOL_VERSION == "2.0"
    assert hasattr(ml, "MAVLINK_MSG_ID_EKF_STATUS_REPORT")


@pytest.fixture
def veh() -> FakeVehicle:
    return FakeVehicle()


@pytest.fixture
def session() -> MavlinkSession:
    return MavlinkSession(vehicle_sysid=SYS)


def test_vehicle_messages_decode_to_si(veh: FakeVehicle, session: MavlinkSession) -> None:
    m = veh.mav
    m.heartbeat_send(ml.MAV_TYPE_SURFACE_BOAT, ml.MAV_AUTOPILOT_ARDUPILOTMEGA, 137, 15, ml.MAV_STATE_ACTIVE)
    m.global_position_int_send(123456, -337654321, 1512345678, 12345, -250, 150, -275, 3, 27000)
    m.gps_raw_int_send(1_700_000_000_123456, 3, -337654000, 1512345000, 11000, 121, 200, 310, 9000, 11,
                       0, 1500, 2500, 120)
    m.attitude_send(5000, 0.01, -0.02, -1.5, 0.0, 0.0, 0.25)
    m.sys_status_send(0x20 | 0x200000, 0x20, 0x20, 100, 12600, -1, 87, 0, 0, 0, 0, 0, 0)
    m.ekf_status_report_send(0x37F, 0.1, 0.2, 0.3, 0.4, 0.0)
    m.system_time_send(1_700_000_000_500000, 6000)
    m.command_ack_send(176, 0, 0, 0, SYS, 191)
    m.named_value_int_send(7000, b"TS_ATTACH", 1)
    events = session.receive(veh.take(), t=42.0)
    hb, gp, gr, att, ss, ekf, st_, ack, attach = events

    assert hb == v.VehicleHeartbeat(t=42.0, sysid=SYS, vehicle_type=11, autopilot=3, base_mode=137, mode=15,
                                    mode_name="GUIDED", armed=True, system_status=4)
    assert gp.lat_deg == pytest.approx(-33.7654321, abs=1e-12)
    assert gp.lon_deg == pytest.approx(151.2345678, abs=1e-12)
    assert (gp.alt_m, gp.relative_alt_m) == pytest.approx((12.345, -0.25))
    assert (gp.vel_north_mps, gp.vel_east_mps, gp.vel_down_mps) == pytest.approx((1.5, -2.75, 0.03))
    assert gp.heading_rad == pytest.approx(3 * math.pi / 2)
    assert gp.time_boot_s == pytest.approx(123.456)
    assert gr.fix_type == v.GpsFix.FIX_3D and gr.has_fix
    assert (gr.lat_deg, gr.lon_deg, gr.alt_m) == pytest.approx((-33.7654, 151.2345, 11.0))
    assert (gr.hdop, gr.h_acc_m, gr.vel_acc_mps) == pytest.approx((1.21, 1.5, 0.12))
    assert (gr.ground_speed_mps, gr.cog_rad, gr.satellites) == pytest.approx((3.1, math.pi / 2, 11))
    assert gr.time_s == pytest.approx(1_700_000_000.123456)
    assert att.yaw_ned_rad == pytest.approx(-1.5) and att.yaw_rate_radps == pytest.approx(0.25)
    assert att.time_boot_s == pytest.approx(5.0)
    assert ss.gps_ok and not ss.prearm_ok
    assert ss.voltage_v == pytest.approx(12.6) and ss.battery_remaining_frac == pytest.approx(0.87)
    assert ekf.position_ok and ekf.compass_variance == pytest.approx(0.4)
    assert st_.time_unix_s == pytest.approx(1_700_000_000.5) and st_.time_boot_s == pytest.approx(6.0)
    assert ack == v.CommandAck(t=42.0, command=176, result=0) and ack.accepted
    assert attach == v.AttachmentReport(t=42.0, time_boot_s=7.0, attached=True)
    assert session.counters["events"] == 9 and session.counters["dropped"] == 0
    assert session.last_heartbeat_t == 42.0


def test_unknown_values_become_none(veh: FakeVehicle, session: MavlinkSession) -> None:
    veh.mav.global_position_int_send(1, 10_000_000, 20_000_000, 0, 0, 0, 0, 0, 65535)
    veh.mav.gps_raw_int_send(0, 1, 0, 0, 0, 65535, 65535, 65535, 65535, 255)
    veh.mav.sys_status_send(0, 0, 0, 0, 65535, -1, -1, 0, 0, 0, 0, 0, 0)
    veh.mav.system_time_send(0, 10)
    gp, gr, ss, st_ = session.receive(veh.take(), t=1.0)
    assert gp.heading_rad is None
    assert (gr.lat_deg, gr.hdop, gr.ground_speed_mps, gr.cog_rad, gr.satellites, gr.h_acc_m) == (None,) * 6
    assert not gr.has_fix
    assert ss.voltage_v is None and ss.battery_remaining_frac is None
    assert st_.time_unix_s is None


def test_rover_mode_names() -> None:
    assert v.mode_name(4) == "HOLD" and v.mode_name(15) == "GUIDED" and v.mode_name(30) == "MODE_30"


def test_statustext_chunks_are_reassembled(veh: FakeVehicle, session: MavlinkSession) -> None:
    long_text = "PreArm: " + "x" * 60  # 68 chars: two chunks
    veh.mav.statustext_send(4, long_text[:50].encode(), 9, 0)
    assert session.receive(veh.take(), 1.0) == []
    veh.mav.statustext_send(4, long_text[50:].encode(), 9, 1)
    veh.mav.statustext_send(6, b"single", 0, 0)
    assert session.receive(veh.take(), 2.0) == [v.StatusText(t=2.0, severity=4, text=long_text),
                                                v.StatusText(t=2.0, severity=6, text="single")]


def test_drops_are_counted_never_raised(session: MavlinkSession) -> None:
    other = FakeVehicle(sysid=SYS + 1)
    other.mav.heartbeat_send(11, 3, 0, 4, 3)
    gimbal = FakeVehicle(compid=154)
    gimbal.mav.heartbeat_send(26, 8, 0, 0, 4)
    echo = FakeVehicle(compid=191)
    echo.mav.heartbeat_send(18, 8, 0, 0, 4)
    veh = FakeVehicle()
    veh.mav.command_ack_send(176, 0, 0, 0, 255, 190)  # answer to a GCS on the same link
    veh.mav.vfr_hud_send(0, 0, 0, 0, 0, 0)  # known, not consumed
    good = bytearray(FakeVehicle().mav.heartbeat_encode(11, 3, 0, 4, 3).pack(FakeVehicle().mav))
    bad_crc = bytes(good[:-1]) + bytes([good[-1] ^ 0xFF])
    unknown = _frame(msg_id=60000, payload=b"\x01\x02", crc_extra=0)
    data = other.take() + gimbal.take() + echo.take() + veh.take() + b"\x00garbage" + bad_crc + unknown
    assert session.receive(data, 1.0) == []
    c = session.counters
    assert (c["other_sysid"], c["other_compid"], c["own_echo"], c["not_for_us"]) == (1, 1, 1, 1)
    assert (c["ignored"], c["malformed"], c["bad_crc"], c["unknown_msgid"]) == (1, 1, 1, 1)
    assert c["dropped"] == 7 and c["events"] == 0 and c["internal_error"] == 0


def test_attachment_is_accepted_from_a_companion_component(session: MavlinkSession) -> None:
    sensor = FakeVehicle(compid=158)
    sensor.mav.named_value_int_send(1, b"TS_ATTACH", 0)
    sensor.mav.named_value_int_send(1, b"OTHER", 0)
    assert session.receive(sensor.take(), 3.0) == [v.AttachmentReport(t=3.0, time_boot_s=0.001, attached=False)]
    assert session.counters["other_compid"] == 1


@pytest.mark.parametrize(
    ("send", "key"),
    [
        (lambda m: m.global_position_int_send(0, 910_000_000, 0, 0, 0, 0, 0, 0, 0), "GLOBAL_POSITION_INT.lat"),
        (lambda m: m.global_position_int_send(0, 0, -1_800_000_001, 0, 0, 0, 0, 0, 0), "GLOBAL_POSITION_INT.lon"),
        (lambda m: m.global_position_int_send(0, 0, 0, 0, 0, 0, 0, 0, 0), "GLOBAL_POSITION_INT.no_position"),
        (lambda m: m.global_position_int_send(0, 1, 1, 0, 0, 6000, 0, 0, 0), "GLOBAL_POSITION_INT.speed"),
        (lambda m: m.global_position_int_send(0, 1, 1, 0, 0, 0, 0, 0, 40000), "GLOBAL_POSITION_INT.hdg"),
        (lambda m: m.gps_raw_int_send(0, 9, 1, 1, 0, 0, 0, 0, 0, 0), "GPS_RAW_INT.fix_type"),
        (lambda m: m.gps_raw_int_send(0, 3, 0, 0, 0, 0, 0, 0, 0, 0), "GPS_RAW_INT.no_position"),
        (lambda m: m.gps_raw_int_send(0, 3, 1, 1, 0, 0, 0, 9000, 0, 0), "GPS_RAW_INT.vel"),
        (lambda m: m.attitude_send(0, 0.0, 0.0, math.nan, 0.0, 0.0, 0.0), "ATTITUDE.yaw"),
        (lambda m: m.attitude_send(0, math.inf, 0.0, 0.0, 0.0, 0.0, 0.0), "ATTITUDE.roll"),
        (lambda m: m.attitude_send(0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0), "ATTITUDE.yaw"),
        (lambda m: m.attitude_send(0, 0.0, 0.0, 0.0, 0.0, 0.0, 100.0), "ATTITUDE.yawspeed"),
        (lambda m: m.ekf_status_report_send(0, math.nan, 0, 0, 0, 0), "EKF_STATUS_REPORT.velocity_variance"),
        (lambda m: m.sys_status_send(0, 0, 0, 0, 0, 0, 120, 0, 0, 0, 0, 0, 0), "SYS_STATUS.battery_remaining"),
        (lambda m: m.named_value_int_send(0, b"TS_ATTACH", 2), "NAMED_VALUE_INT.TS_ATTACH.value"),
        (lambda m: m.statustext_send(9, b"x"), "STATUSTEXT.severity"),
    ],
)
def test_absurd_values_are_rejected_and_counted(veh: FakeVehicle, session: MavlinkSession, send, key) -> None:
    send(veh.mav)
    assert session.receive(veh.take(), 1.0) == []
    assert session.rejections == {key: 1}
    assert session.counters["rejected"] == 1 and session.counters["internal_error"] == 0


# ------------------------------------------------------------------ encoding


def _x25(data: bytes) -> int:
    """CRC-16/MCRF4XX as the MAVLink spec defines it, written from the spec (not pymavlink's)."""
    crc = 0xFFFF
    for byte in data:
        tmp = byte ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def _frame(msg_id: int, payload: bytes, crc_extra: int, seq: int = 0, sysid: int = SYS, compid: int = 1) -> bytes:
    """A MAVLink 2 frame built from the spec: trailing zeros stripped (keeping one byte), X.25 + crc_extra."""
    body = payload.rstrip(b"\x00") or payload[:1]
    header = struct.pack("<BBBBBBBHB", 0xFD, len(body), 0, 0, seq, sysid, compid, msg_id & 0xFFFF, msg_id >> 16)
    crc = _x25(header[1:] + body + bytes([crc_extra]))
    return header + body + struct.pack("<H", crc)


def test_heartbeat_bytes_match_the_spec(session: MavlinkSession) -> None:
    # HEARTBEAT (id 0, crc_extra 50): custom_mode u32, type, autopilot, base_mode, system_status, mavlink_version
    payload = struct.pack("<IBBBBB", 0, 18, 8, 0, 4, 3)
    assert session.encode(v.Heartbeat()) == _frame(0, payload, 50, seq=0, compid=191)
    assert session.encode(v.Heartbeat()) == _frame(0, payload, 50, seq=1, compid=191)


def test_velocity_setpoint_bytes_match_the_spec(session: MavlinkSession) -> None:
    session.on_tick(12.5)  # the heartbeat takes seq 0; time_boot_ms follows the last t
    got = session.encode(v.VelocitySetpoint(vel_east_mps=0.75, vel_north_mps=-1.25, yaw_ned_rad=2.0))
    # SET_POSITION_TARGET_GLOBAL_INT (86, crc_extra 5), fields in MAVLink wire order (by size)
    payload = struct.pack("<Iiifffffffff HBBB", 12500, 0, 0, 0.0, -1.25, 0.75, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0,
                          MASK_VELOCITY_YAW, SYS, 1, 5)
    assert got == _frame(86, payload, 5, seq=1, compid=191)


def test_commands_decode_in_pymavlink_as_ardupilot_expects(session: MavlinkSession) -> None:
    rx = ml.MAVLink(None)
    rx.robust_parsing = True

    def decode(cmd: v.VehicleCommand):
        (msg,) = rx.parse_buffer(session.encode(cmd))
        assert (msg.get_srcSystem(), msg.get_srcComponent()) == (SYS, 191)
        return msg

    m = decode(v.SetMode(mode=v.RoverMode.GUIDED))
    assert (m.command, m.param1, m.param2, m.target_system, m.target_component) == (176, 1.0, 15.0, SYS, 1)
    m = decode(v.Arm(arm=True, force=True))
    assert (m.command, m.param1, m.param2) == (400, 1.0, 2989.0)
    m = decode(v.Arm(arm=False, force=True))
    assert (m.param1, m.param2) == (0.0, 21196.0)
    assert decode(v.Arm(arm=True)).param2 == 0.0
    m = decode(v.RequestMessageInterval(msg_id=33, interval_s=0.1))
    assert (m.command, m.param1, m.param2, m.param3) == (511, 33.0, 100000.0, 0.0)
    assert decode(v.RequestMessageInterval(msg_id=33, interval_s=-1)).param2 == -1.0
    m = decode(v.RequestMessage(msg_id=242))
    assert (m.command, m.param1) == (512, 242.0)
    m = decode(v.RequestDataStream(stream_id=6, rate_hz=10))
    assert (m.req_stream_id, m.req_message_rate, m.start_stop, m.target_system) == (6, 10, 1, SYS)
    m = decode(v.VelocitySetpoint(vel_east_mps=1.0, vel_north_mps=0.0))
    assert (m.type_mask, m.vx, m.vy, m.yaw, m.coordinate_frame) == (MASK_VELOCITY, 0.0, 1.0, 0.0, 5)
    m = decode(v.VelocitySetpoint(vel_east_mps=0.0, vel_north_mps=1.0, yaw_ned_rad=3 * math.pi / 2))
    assert m.yaw == pytest.approx(-math.pi / 2)


def test_sequence_number_wraps() -> None:
    s = MavlinkSession(vehicle_sysid=1)
    seqs = [s.encode(v.Heartbeat())[4] for _ in range(258)]
    assert seqs[:3] == [0, 1, 2] and seqs[255:] == [255, 0, 1]


def test_invalid_commands_cannot_be_built() -> None:
    with pytest.raises(ValueError, match="vel_east_mps"):
        v.VelocitySetpoint(vel_east_mps=math.nan, vel_north_mps=0.0)
    with pytest.raises(ValueError, match="interval_s"):
        v.RequestMessageInterval(msg_id=33, interval_s=math.inf)
    with pytest.raises(TypeError, match="command"):
        MavlinkSession(vehicle_sysid=1).encode("HOLD")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="vehicle_sysid"):
        MavlinkSession(vehicle_sysid=0)
