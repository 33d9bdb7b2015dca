"""sitl.mavfast against pymavlink: the same bytes for every message the SITL sends, the same decoded
messages for whole frames, and pymavlink's parser for everything else."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from sitl.ahrs import Ahrs  # noqa: E402
from sitl.autopilot import Autopilot, Mode  # noqa: E402
from sitl.mavfast import FastEncoder, Frame, pack_frame, parse_datagram  # noqa: E402
from sitl.params import AutopilotParams, ParamTable  # noqa: E402
from sitl.telemetry import BUILDERS, Geo, TelemetryContext  # noqa: E402
from tugswarm.core.frames import GeoOrigin  # noqa: E402

ORIGIN = GeoOrigin(38.98290, -76.48410, 0.0)


def _contexts():
    """Telemetry contexts in the states that change what the builders send (booting, holding, guided)."""
    geo = Geo(ORIGIN)
    for tracker in (False, True):
        ap, ahrs = Autopilot(ParamTable(AutopilotParams(sysid=9)), tracker=tracker), Ahrs()
        yield "boot", ap, ahrs, geo, tracker
        t = 0.0
        for k in range(150):
            t = k * 0.02
            ahrs.update_gps(t, 3.0 + 0.01 * k, -4.0, 0.5, -0.25, 0.02)
            ahrs.update_compass(t, 1.0 - 0.01 * k, -0.3)
            ap.update_nav(ahrs.nav(t))
            ap.step(t, 0.02)
        yield "hold", ap, ahrs, geo, tracker
        if not tracker:
            assert ap.set_mode(Mode.GUIDED) and ap.arm(force=True)
            ap.guided_heading_and_speed(2.5, 0.4)
            for k in range(150, 200):
                t = k * 0.02
                ap.update_nav(ahrs.nav(t))
                ap.step(t, 0.02)
            yield "guided", ap, ahrs, geo, tracker
            ap.guided_location(10.0, -3.0)
            for k in range(200, 250):
                t = k * 0.02
                ap.update_nav(ahrs.nav(t))
                ap.step(t, 0.02)
            yield "guided to a location", ap, ahrs, geo, tracker


@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_fast_frames_pack_to_pymavlink_bytes_for_every_builder(name):
    packed = 0
    for _state, ap, ahrs, geo, tracker in _contexts():
        real = mavlink2.MAVLink(None, srcSystem=9, srcComponent=1)
        fast = FastEncoder(mavlink2.MAVLink(None, srcSystem=9, srcComponent=1))
        for seq in (0, 1, 255):
            for attached in (False, True):
                want = BUILDERS[name](TelemetryContext(real, ap, ahrs, geo, tracker, attached, 1.7e9))
                got = BUILDERS[name](TelemetryContext(fast, ap, ahrs, geo, tracker, attached, 1.7e9))
                assert (want is None) == (got is None)
                if want is None:
                    continue
                real.seq = seq
                if isinstance(got, Frame):
                    assert pack_frame(got, seq, 9, 1) == bytes(want.pack(real))
                    packed += 1
                else:  # arrays or targets: the real pymavlink object
                    assert bytes(got.pack(real)) == bytes(want.pack(real))
    fast_names = {"HEARTBEAT", "SYS_STATUS", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD",
                  "LOCAL_POSITION_NED", "SYSTEM_TIME", "EKF_STATUS_REPORT", "NAMED_VALUE_INT",
                  "SERVO_OUTPUT_RAW", "NAV_CONTROLLER_OUTPUT", "POSITION_TARGET_GLOBAL_INT", "GPS_GLOBAL_ORIGIN",
                  "EXTENDED_SYS_STATE"}
    assert (packed > 0) == (name in fast_names)


def test_pack_frame_fills_extension_defaults_and_truncates_zeros():
    real = mavlink2.MAVLink(None, srcSystem=3, srcComponent=1)
    fast = FastEncoder(real)
    for args in [(0, 0, 0, 0, 0, 0, 0, 0, 0, 0), (12345, 3, 1, 2, 3, 4, 5, 6, 7, 8), (1, 3, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10)]:
        want = bytes(real.gps_raw_int_encode(*args).pack(real))
        assert pack_frame(fast.gps_raw_int_encode(*args), real.seq, 3, 1) == want
    assert pack_frame(fast.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0, 3, 1) == bytes(
        real.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(real))
    with pytest.raises(TypeError, match="ATTITUDE"):
        pack_frame(fast.attitude_encode(0, 0.0), 0, 3, 1)
    # targeted and array messages stay pymavlink objects
    assert isinstance(fast.command_ack_encode(400, 0, 0, 0, 255, 190), mavlink2.MAVLink_command_ack_message)
    assert isinstance(fast.home_position_encode(1, 2, 3, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0),
                      mavlink2.MAVLink_home_position_message)


def _frames() -> list[bytes]:
    """A mix of incoming messages (arrays, chars, targets, extensions) encoded by pymavlink."""
    enc = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    msgs = [
        enc.heartbeat_encode(6, 8, 0, 0, 0),
        enc.set_position_target_local_ned_encode(10, 1, 1, 1, 3559, 0.0, 0.0, 0.0, 0.1, -0.2, 0.0, 0, 0, 0, 0.5, 0),
        enc.set_position_target_local_ned_encode(0, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
        enc.set_position_target_global_int_encode(5, 1, 1, 6, 3576, 389829000, -764841000, 0.0, 0.3, 0.1, 0, 0, 0,
                                                  0, 0, 0),
        enc.command_long_encode(1, 1, 511, 0, 33, 200000, 0, 0, 0, 0, 0),
        enc.command_int_encode(1, 1, 6, 192, 0, 0, -1, 0, 0, 0, 389829000, -764841000, 0.0),
        enc.param_set_encode(1, 1, b"WP_SPEED", 0.4, 9),
        enc.param_request_read_encode(1, 1, b"SR0_POSITION", -1),
        enc.set_attitude_target_encode(1, 1, 1, 7, [0.7071, 0.0, 0.0, 0.7071], 0.0, 0.0, 0.2, 0.5),
        enc.request_data_stream_encode(1, 1, 0, 4, 1),
        enc.timesync_encode(0, 123456789),
        enc.mission_request_int_encode(1, 1, 0, 0),
        enc.statustext_encode(6, b"hello"),
    ]
    out = []
    for m in msgs:
        out.append(bytes(m.pack(enc)))
        enc.seq = (enc.seq + 1) % 256
    return out


def _same(a: mavlink2.MAVLink_message, b: mavlink2.MAVLink_message) -> None:
    assert a.get_type() == b.get_type() and a.to_dict() == b.to_dict()
    for getter in ("get_srcSystem", "get_srcComponent", "get_seq", "get_msgId", "get_msgbuf", "get_payload",
                   "get_crc", "get_signed", "get_link_id"):
        assert getattr(a, getter)() == getattr(b, getter)(), getter
    assert vars(a._header) == vars(b._header)
    assert sorted(vars(a)) == sorted(vars(b))


def test_parse_datagram_decodes_whole_frames_as_pymavlink_does():
    frames = _frames()
    for data in frames + [b"".join(frames[:3]), b"".join(frames)]:
        got = parse_datagram(data)
        parser = mavlink2.MAVLink(None)
        parser.robust_parsing = True
        want = parser.parse_buffer(data)
        assert got is not None and len(got) == len(want)
        for a, b in zip(got, want, strict=True):
            _same(a, b)


def test_parse_datagram_leaves_everything_else_to_pymavlink():
    frame = _frames()[1]
    bad_crc = bytearray(frame)
    bad_crc[-1] ^= 0xFF
    signed = bytearray(frame)
    signed[2] = 1
    v1 = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    v1_frame = bytes(v1.heartbeat_encode(6, 8, 0, 0, 0).pack(v1, force_mavlink1=True))
    unknown = bytearray(frame)
    unknown[7:10] = (0xFF, 0xFF, 0x7F)
    for data in (b"", frame[:-1], frame + frame[:5], bytes(bad_crc), bytes(signed), v1_frame, b"garbage" + frame,
                 bytes(unknown), frame + b"\x00"):
        assert parse_datagram(data) is None


@pytest.mark.parametrize("angle", [0.0, 1.0, -2.5, math.pi])
def test_fast_encoder_delegates_everything_but_encoders(angle):
    real = mavlink2.MAVLink(None, srcSystem=4, srcComponent=1)
    fast = FastEncoder(real)
    assert fast.srcSystem == 4 and fast.seq == real.seq
    frame = fast.attitude_encode(1000, 0.0, 0.0, angle, 0.0, 0.0, -0.1)
    assert pack_frame(frame, 7, 4, 1) == bytes(_with_seq(real, 7).attitude_encode(1000, 0.0, 0.0, angle, 0.0, 0.0,
                                                                                   -0.1).pack(real))


def _with_seq(mav: mavlink2.MAVLink, seq: int) -> mavlink2.MAVLink:
    mav.seq = seq
    return mav
