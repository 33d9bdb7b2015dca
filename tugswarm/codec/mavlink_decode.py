"""MAVLink message -> `tugswarm.core.vehicle` values: unit conversion and validation, one function each.

The only place where MAVLink's scaled integers become SI: degE7 -> deg, mm -> m, cm/s -> m/s,
cdeg -> rad, ms/us -> s. Each decoder takes a decoded pymavlink message and the receive time and
returns one value, or raises `DecodeError` (kind = message name, reason = the offending field) for
NaN, infinite or absurd input, which the session counts and drops. "Absurd" is judged by what an
ArduPilot boat can send, not by what is plausible for a tug: the estimator's gating does the rest.

Internal module of `tugswarm.codec.mavlink`; pure (no I/O).
"""

from __future__ import annotations

import math
from typing import Any

from tugswarm.codec.errors import DecodeError
from tugswarm.core.vehicle import (
    Attitude,
    AttachmentReport,
    CommandAck,
    EkfStatus,
    GlobalPosition,
    GpsRaw,
    StatusText,
    SysStatus,
    VehicleHeartbeat,
    VehicleTime,
    mode_name,
)

__all__ = [
    "ATTACH_NAME",
    "MAX_SPEED_MPS",
    "MAX_RATE_RADPS",
    "decode_heartbeat",
    "decode_global_position",
    "decode_gps_raw",
    "decode_attitude",
    "decode_sys_status",
    "decode_ekf_status",
    "decode_system_time",
    "decode_command_ack",
    "decode_statustext",
    "decode_attachment",
]

ATTACH_NAME = "TS_ATTACH"
"""NAMED_VALUE_INT name of the attachment sensor (architecture.md)."""

MAX_SPEED_MPS = 50.0
"""Ground speeds above this are rejected as absurd (a planing boat does < 30 m/s)."""

MAX_RATE_RADPS = 20.0
"""Yaw rates above this are rejected as absurd (> 3 turns per second)."""

_CDEG_TO_RAD = math.pi / 18000.0
_UINT16_MAX = 65535
_SAFETY_ARMED = 128


def _reject(kind: str, reason: str, detail: Any = "") -> DecodeError:
    return DecodeError(kind, reason, str(detail))


def _lat_lon(kind: str, lat_e7: int, lon_e7: int) -> tuple[float, float]:
    if not -900_000_000 <= lat_e7 <= 900_000_000:
        raise _reject(kind, "lat", lat_e7)
    if not -1_800_000_000 <= lon_e7 <= 1_800_000_000:
        raise _reject(kind, "lon", lon_e7)
    if lat_e7 == 0 and lon_e7 == 0:
        # ArduPilot sends 0/0 before its first fix ("stale data is sent if there is no fix").
        raise _reject(kind, "no_position")
    return lat_e7 / 1e7, lon_e7 / 1e7


def _cdeg_heading(kind: str, field: str, cdeg: int) -> float | None:
    """0..36000 cdeg -> [0, 2 pi) rad; UINT16_MAX means unknown."""
    if cdeg == _UINT16_MAX:
        return None
    if not 0 <= cdeg <= 36000:
        raise _reject(kind, field, cdeg)
    return (cdeg % 36000) * _CDEG_TO_RAD


def _finite(kind: str, field: str, value: float) -> float:
    if not math.isfinite(value):
        raise _reject(kind, field, value)
    return float(value)


def decode_heartbeat(msg: Any, t: float) -> VehicleHeartbeat:
    """HEARTBEAT -> `VehicleHeartbeat` (armed from base_mode bit 128, mode from custom_mode)."""
    return VehicleHeartbeat(
        t=t,
        sysid=msg.get_srcSystem(),
        vehicle_type=msg.type,
        autopilot=msg.autopilot,
        base_mode=msg.base_mode,
        mode=msg.custom_mode,
        mode_name=mode_name(msg.custom_mode),
        armed=bool(msg.base_mode & _SAFETY_ARMED),
        system_status=msg.system_status,
    )


def decode_global_position(msg: Any, t: float) -> GlobalPosition:
    """GLOBAL_POSITION_INT -> `GlobalPosition` (degE7, mm, cm/s, cdeg -> SI)."""
    kind = "GLOBAL_POSITION_INT"
    lat, lon = _lat_lon(kind, msg.lat, msg.lon)
    vn, ve, vd = msg.vx * 0.01, msg.vy * 0.01, msg.vz * 0.01
    if math.hypot(vn, ve) > MAX_SPEED_MPS:
        raise _reject(kind, "speed", (msg.vx, msg.vy))
    return GlobalPosition(
        t=t,
        time_boot_s=msg.time_boot_ms * 1e-3,
        lat_deg=lat,
        lon_deg=lon,
        alt_m=msg.alt * 1e-3,
        relative_alt_m=msg.relative_alt * 1e-3,
        vel_north_mps=vn,
        vel_east_mps=ve,
        vel_down_mps=vd,
        heading_rad=_cdeg_heading(kind, "hdg", msg.hdg),
    )


def decode_gps_raw(msg: Any, t: float) -> GpsRaw:
    """GPS_RAW_INT -> `GpsRaw`. Without a fix (fix_type < 2) the position is None, not an error."""
    kind = "GPS_RAW_INT"
    if not 0 <= msg.fix_type <= 8:
        raise _reject(kind, "fix_type", msg.fix_type)
    lat = lon = alt = None
    if msg.fix_type >= 2:
        lat, lon = _lat_lon(kind, msg.lat, msg.lon)
        alt = msg.alt * 1e-3
    speed = None if msg.vel == _UINT16_MAX else msg.vel * 0.01
    if speed is not None and speed > MAX_SPEED_MPS:
        raise _reject(kind, "vel", msg.vel)
    # MAVLink 2 extensions arrive as 0 when the sender's dialect predates them: 0 = not reported.
    h_acc = getattr(msg, "h_acc", 0)
    vel_acc = getattr(msg, "vel_acc", 0)
    return GpsRaw(
        t=t,
        time_s=msg.time_usec * 1e-6,
        fix_type=msg.fix_type,
        lat_deg=lat,
        lon_deg=lon,
        alt_m=alt,
        hdop=None if msg.eph == _UINT16_MAX else msg.eph * 0.01,
        h_acc_m=h_acc * 1e-3 if h_acc else None,
        vel_acc_mps=vel_acc * 1e-3 if vel_acc else None,
        ground_speed_mps=speed,
        cog_rad=_cdeg_heading(kind, "cog", msg.cog),
        satellites=None if msg.satellites_visible == 255 else msg.satellites_visible,
    )


def decode_attitude(msg: Any, t: float) -> Attitude:
    """ATTITUDE -> `Attitude` (already rad and rad/s; only validated)."""
    kind = "ATTITUDE"
    limit = math.pi + 1e-3  # float32 rounding of +-pi
    angles = {}
    for field in ("roll", "pitch", "yaw"):
        value = _finite(kind, field, getattr(msg, field))
        if abs(value) > limit:
            raise _reject(kind, field, value)
        angles[field] = max(-math.pi, min(math.pi, value))
    rate = _finite(kind, "yawspeed", msg.yawspeed)
    if abs(rate) > MAX_RATE_RADPS:
        raise _reject(kind, "yawspeed", rate)
    return Attitude(
        t=t,
        time_boot_s=msg.time_boot_ms * 1e-3,
        roll_rad=angles["roll"],
        pitch_rad=angles["pitch"],
        yaw_ned_rad=angles["yaw"],
        yaw_rate_radps=rate,
    )


def decode_sys_status(msg: Any, t: float) -> SysStatus:
    """SYS_STATUS -> `SysStatus` (mV -> V, % -> fraction)."""
    kind = "SYS_STATUS"
    remaining = msg.battery_remaining
    if remaining != -1 and not 0 <= remaining <= 100:
        raise _reject(kind, "battery_remaining", remaining)
    return SysStatus(
        t=t,
        sensors_present=msg.onboard_control_sensors_present,
        sensors_enabled=msg.onboard_control_sensors_enabled,
        sensors_health=msg.onboard_control_sensors_health,
        voltage_v=None if msg.voltage_battery == _UINT16_MAX else msg.voltage_battery * 1e-3,
        battery_remaining_frac=None if remaining == -1 else remaining * 0.01,
    )


def decode_ekf_status(msg: Any, t: float) -> EkfStatus:
    """EKF_STATUS_REPORT -> `EkfStatus`."""
    kind = "EKF_STATUS_REPORT"
    return EkfStatus(
        t=t,
        flags=msg.flags,
        velocity_variance=_finite(kind, "velocity_variance", msg.velocity_variance),
        pos_horiz_variance=_finite(kind, "pos_horiz_variance", msg.pos_horiz_variance),
        compass_variance=_finite(kind, "compass_variance", msg.compass_variance),
    )


def decode_system_time(msg: Any, t: float) -> VehicleTime:
    """SYSTEM_TIME -> `VehicleTime` (us, ms -> s; unix time 0 = unknown)."""
    return VehicleTime(
        t=t,
        time_boot_s=msg.time_boot_ms * 1e-3,
        time_unix_s=msg.time_unix_usec * 1e-6 if msg.time_unix_usec else None,
    )


def decode_command_ack(msg: Any, t: float) -> CommandAck:
    """COMMAND_ACK -> `CommandAck` (the session has already checked that it is addressed to us)."""
    return CommandAck(t=t, command=msg.command, result=msg.result)


def decode_statustext(severity: int, text: str, t: float) -> StatusText:
    """A reassembled STATUSTEXT -> `StatusText`."""
    if not 0 <= severity <= 7:
        raise _reject("STATUSTEXT", "severity", severity)
    return StatusText(t=t, severity=severity, text=text)


def decode_attachment(msg: Any, t: float) -> AttachmentReport:
    """NAMED_VALUE_INT ``TS_ATTACH`` -> `AttachmentReport`; any value but 0 or 1 is rejected."""
    if msg.value not in (0, 1):
        raise _reject("NAMED_VALUE_INT", "TS_ATTACH.value", msg.value)
    return AttachmentReport(t=t, time_boot_s=msg.time_boot_ms * 1e-3, attached=msg.value == 1)
