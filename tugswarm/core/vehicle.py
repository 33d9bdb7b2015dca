"""The vehicle-side vocabulary: what the autopilot tells the tug core, and what the core asks of it.

These are the plain values that `tugswarm.codec.mavlink.MavlinkSession` produces from, and encodes
into, MAVLink bytes. They know nothing about MAVLink framing, scaled integers or pymavlink: every
quantity is SI (metres, seconds, m/s, radians) and the MAVLink scaled integers (degE7, mm, cm/s,
cdeg, ms since boot) are converted in the codec and nowhere else.

Angles: a *heading* (``heading_rad``, ``yaw_ned_rad``, ``cog_rad``) is a compass angle, clockwise
from true north, exactly what MAVLink carries; turn it into the world frame's ENU yaw with
`tugswarm.core.frames.compass_to_yaw`. Velocities keep MAVLink's NED split (``vel_north_mps``,
``vel_east_mps``), named so they cannot be confused with ENU (x, y).

Rules:
1. Every inbound value carries ``t``: the receive time in seconds (monotonic, or sim seconds under a
   sim clock) stamped by the shell. ``time_boot_s`` is the autopilot's time since boot in seconds
   (wraps after 49.7 days), for ordering only.
2. Values validate on construction (a NaN position cannot exist); the codec rejects and counts bad
   input before it gets here, so a ``ValueError`` from these constructors in the codec is a bug.
3. Pure: no pymavlink, no I/O (tests/test_architecture.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

__all__ = [
    "RoverMode",
    "MavResult",
    "MavCmd",
    "GpsFix",
    "mode_name",
    "VehicleHeartbeat",
    "GlobalPosition",
    "GpsRaw",
    "Attitude",
    "SysStatus",
    "EkfStatus",
    "VehicleTime",
    "CommandAck",
    "StatusText",
    "AttachmentReport",
    "VehicleEvent",
    "SetMode",
    "Arm",
    "VelocitySetpoint",
    "RequestMessageInterval",
    "RequestMessage",
    "RequestDataStream",
    "Heartbeat",
    "VehicleCommand",
]


class RoverMode(IntEnum):
    """ArduPilot Rover ``custom_mode`` numbers (Rover/mode.h; reference §1.2)."""

    MANUAL = 0
    ACRO = 1
    LEARNING = 2
    STEERING = 3
    HOLD = 4
    LOITER = 5
    FOLLOW = 6
    SIMPLE = 7
    DOCK = 8
    CIRCLE = 9
    AUTO = 10
    RTL = 11
    SMART_RTL = 12
    GUIDED = 15
    INITIALISING = 16


class MavResult(IntEnum):
    """``MAV_RESULT`` of a COMMAND_ACK (common.xml)."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6


class MavCmd(IntEnum):
    """The ``MAV_CMD`` ids the daemon sends, so a `CommandAck` can be matched without pymavlink."""

    DO_SET_MODE = 176
    COMPONENT_ARM_DISARM = 400
    SET_MESSAGE_INTERVAL = 511
    REQUEST_MESSAGE = 512


class GpsFix(IntEnum):
    """``GPS_FIX_TYPE`` of GPS_RAW_INT."""

    NO_GPS = 0
    NO_FIX = 1
    FIX_2D = 2
    FIX_3D = 3
    DGPS = 4
    RTK_FLOAT = 5
    RTK_FIXED = 6
    STATIC = 7
    PPP = 8


def mode_name(mode: int) -> str:
    """The Rover name of a ``custom_mode`` number, ``"MODE_<n>"`` for numbers Rover does not define."""
    try:
        return RoverMode(mode).name
    except ValueError:
        return f"MODE_{mode}"


def _finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ValueError(f"{name}: must be finite, got {value!r}")


def _opt_finite(name: str, value: float | None) -> None:
    if value is not None:
        _finite(name, value)


def _u8(name: str, value: int) -> None:
    if not 0 <= value <= 255:
        raise ValueError(f"{name}: must be in 0..255, got {value!r}")


# --------------------------------------------------------------------------------------------
# Inbound: vehicle -> core
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleHeartbeat:
    """HEARTBEAT from the autopilot component (1 Hz). Link health is judged from these."""

    t: float
    sysid: int
    """MAVLink system id of the sender."""
    vehicle_type: int
    """``MAV_TYPE`` (11 = SURFACE_BOAT, 10 = GROUND_ROVER)."""
    autopilot: int
    """``MAV_AUTOPILOT`` (3 = ARDUPILOTMEGA)."""
    base_mode: int
    """``MAV_MODE_FLAG`` bits as sent (bit 128 = armed)."""
    mode: int
    """Rover ``custom_mode`` number; compare with `RoverMode` (unknown numbers are kept as they are)."""
    mode_name: str
    """`mode_name` of ``mode``."""
    armed: bool
    """``base_mode & MAV_MODE_FLAG_SAFETY_ARMED``."""
    system_status: int
    """``MAV_STATE`` (3 STANDBY in HOLD, 4 ACTIVE, 5 CRITICAL on failsafe)."""

    def __post_init__(self) -> None:
        _finite("t", self.t)
        for name in ("sysid", "vehicle_type", "autopilot", "base_mode", "system_status"):
            _u8(name, getattr(self, name))
        if not 0 <= self.mode < 2**32:
            raise ValueError(f"mode: must be a uint32, got {self.mode!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class GlobalPosition:
    """GLOBAL_POSITION_INT: the autopilot's fused position and ground velocity."""

    t: float
    time_boot_s: float
    """Autopilot time since boot [s] (wraps after 49.7 days)."""
    lat_deg: float
    """WGS-84 latitude [deg], -90..90."""
    lon_deg: float
    """WGS-84 longitude [deg], -180..180."""
    alt_m: float
    """Altitude above mean sea level [m]."""
    relative_alt_m: float
    """Altitude above home [m]."""
    vel_north_mps: float
    """Ground velocity, north component [m/s]."""
    vel_east_mps: float
    """Ground velocity, east component [m/s]."""
    vel_down_mps: float
    """Ground velocity, down component [m/s]."""
    heading_rad: float | None
    """Compass heading (vehicle yaw) [rad], clockwise from north, in [0, 2 pi); None if unknown."""

    def __post_init__(self) -> None:
        for name in ("t", "time_boot_s", "alt_m", "relative_alt_m", "vel_north_mps", "vel_east_mps", "vel_down_mps"):
            _finite(name, getattr(self, name))
        if not -90.0 <= self.lat_deg <= 90.0:
            raise ValueError(f"lat_deg: must be in [-90, 90], got {self.lat_deg!r}")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"lon_deg: must be in [-180, 180], got {self.lon_deg!r}")
        if self.heading_rad is not None and not 0.0 <= self.heading_rad < 2.0 * math.pi:
            raise ValueError(f"heading_rad: must be in [0, 2 pi), got {self.heading_rad!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class GpsRaw:
    """GPS_RAW_INT: the raw receiver solution (not the EKF). Position fields are None without a fix."""

    t: float
    time_s: float
    """Receiver timestamp [s] (UNIX epoch or time since boot, as the autopilot fills it)."""
    fix_type: int
    """`GpsFix` value; below FIX_2D the position fields are None."""
    lat_deg: float | None
    """WGS-84 latitude [deg]."""
    lon_deg: float | None
    """WGS-84 longitude [deg]."""
    alt_m: float | None
    """Altitude above mean sea level [m]."""
    hdop: float | None
    """Horizontal dilution of precision [-] (MAVLink ``eph``/100); None if unknown."""
    h_acc_m: float | None
    """Horizontal position accuracy, 1 sigma [m] (``h_acc``); None if not reported."""
    vel_acc_mps: float | None
    """Speed accuracy [m/s] (``vel_acc``); None if not reported."""
    ground_speed_mps: float | None
    """Ground speed [m/s]; None if unknown."""
    cog_rad: float | None
    """Course over ground [rad], clockwise from north, in [0, 2 pi); None if unknown."""
    satellites: int | None
    """Satellites visible; None if unknown."""

    def __post_init__(self) -> None:
        _finite("t", self.t)
        _finite("time_s", self.time_s)
        if self.fix_type not in GpsFix._value2member_map_:
            raise ValueError(f"fix_type: must be a GPS_FIX_TYPE 0..8, got {self.fix_type!r}")
        if self.lat_deg is not None and not -90.0 <= self.lat_deg <= 90.0:
            raise ValueError(f"lat_deg: must be in [-90, 90], got {self.lat_deg!r}")
        if self.lon_deg is not None and not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"lon_deg: must be in [-180, 180], got {self.lon_deg!r}")
        for name in ("alt_m", "hdop", "h_acc_m", "vel_acc_mps", "ground_speed_mps"):
            _opt_finite(name, getattr(self, name))
        if self.cog_rad is not None and not 0.0 <= self.cog_rad < 2.0 * math.pi:
            raise ValueError(f"cog_rad: must be in [0, 2 pi), got {self.cog_rad!r}")

    @property
    def has_fix(self) -> bool:
        """True when the receiver reports at least a 2-D fix with a position."""
        return self.fix_type >= GpsFix.FIX_2D and self.lat_deg is not None


@dataclass(frozen=True, slots=True, kw_only=True)
class Attitude:
    """ATTITUDE: the AHRS orientation. ``yaw_ned_rad`` is the compass heading in (-pi, pi]."""

    t: float
    time_boot_s: float
    roll_rad: float
    """Roll [rad]."""
    pitch_rad: float
    """Pitch [rad]."""
    yaw_ned_rad: float
    """Yaw about NED down [rad], clockwise from north, in [-pi, pi]."""
    yaw_rate_radps: float
    """Yaw rate about NED down [rad/s], positive turning clockwise seen from above."""

    def __post_init__(self) -> None:
        for name in ("t", "time_boot_s", "roll_rad", "pitch_rad", "yaw_ned_rad", "yaw_rate_radps"):
            _finite(name, getattr(self, name))


@dataclass(frozen=True, slots=True, kw_only=True)
class SysStatus:
    """SYS_STATUS: sensor health bits and battery. Bits are ``MAV_SYS_STATUS_SENSOR`` values."""

    t: float
    sensors_present: int
    sensors_enabled: int
    sensors_health: int
    voltage_v: float | None
    """Battery voltage [V]; None if unknown."""
    battery_remaining_frac: float | None
    """Remaining battery, 0..1; None if unknown."""

    GPS = 0x20
    AHRS = 0x200000
    PREARM_CHECK = 0x10000000

    def __post_init__(self) -> None:
        _finite("t", self.t)
        _opt_finite("voltage_v", self.voltage_v)
        if self.battery_remaining_frac is not None and not 0.0 <= self.battery_remaining_frac <= 1.0:
            raise ValueError(f"battery_remaining_frac: must be in [0, 1], got {self.battery_remaining_frac!r}")

    def healthy(self, bit: int) -> bool:
        """True when sensor ``bit`` is present and healthy (MAVSDK's rule: the enabled bit is ignored)."""
        return bool(self.sensors_present & bit) and bool(self.sensors_health & bit)

    @property
    def gps_ok(self) -> bool:
        """GPS present with a fix."""
        return self.healthy(self.GPS)

    @property
    def prearm_ok(self) -> bool:
        """Pre-arm checks pass (or the vehicle is armed)."""
        return self.healthy(self.PREARM_CHECK)


@dataclass(frozen=True, slots=True, kw_only=True)
class EkfStatus:
    """EKF_STATUS_REPORT (ardupilotmega): EKF solution flags and normalised innovation variances."""

    t: float
    flags: int
    """``EKF_STATUS_FLAGS`` bits (0x37F = everything good in SITL)."""
    velocity_variance: float
    pos_horiz_variance: float
    compass_variance: float

    POS_HORIZ_ABS = 0x10
    CONST_POS_MODE = 0x80
    UNINITIALIZED = 0x400

    def __post_init__(self) -> None:
        for name in ("t", "velocity_variance", "pos_horiz_variance", "compass_variance"):
            _finite(name, getattr(self, name))

    @property
    def position_ok(self) -> bool:
        """An absolute horizontal position is available and the EKF is not in constant-position mode."""
        return bool(self.flags & self.POS_HORIZ_ABS) and not self.flags & (self.CONST_POS_MODE | self.UNINITIALIZED)


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleTime:
    """SYSTEM_TIME: pairs the autopilot's boot clock with the receive time."""

    t: float
    time_boot_s: float
    time_unix_s: float | None
    """Autopilot UNIX time [s]; None when the autopilot has no wall clock yet."""

    def __post_init__(self) -> None:
        _finite("t", self.t)
        _finite("time_boot_s", self.time_boot_s)
        _opt_finite("time_unix_s", self.time_unix_s)


@dataclass(frozen=True, slots=True, kw_only=True)
class CommandAck:
    """COMMAND_ACK addressed to us (or broadcast). ``command`` is a MAV_CMD id, ``result`` a `MavResult`."""

    t: float
    command: int
    result: int

    def __post_init__(self) -> None:
        _finite("t", self.t)

    @property
    def accepted(self) -> bool:
        """True for MAV_RESULT_ACCEPTED."""
        return self.result == MavResult.ACCEPTED


@dataclass(frozen=True, slots=True, kw_only=True)
class StatusText:
    """STATUSTEXT (chunks reassembled). ``severity`` is MAV_SEVERITY: 0 EMERGENCY .. 7 DEBUG."""

    t: float
    severity: int
    text: str

    def __post_init__(self) -> None:
        _finite("t", self.t)


@dataclass(frozen=True, slots=True, kw_only=True)
class AttachmentReport:
    """NAMED_VALUE_INT ``TS_ATTACH`` from the magnet sensor (architecture.md): 1 attached, 0 free."""

    t: float
    time_boot_s: float
    attached: bool

    def __post_init__(self) -> None:
        _finite("t", self.t)
        _finite("time_boot_s", self.time_boot_s)


VehicleEvent = (
    VehicleHeartbeat
    | GlobalPosition
    | GpsRaw
    | Attitude
    | SysStatus
    | EkfStatus
    | VehicleTime
    | CommandAck
    | StatusText
    | AttachmentReport
)
"""Everything `MavlinkSession.receive` can return."""


# --------------------------------------------------------------------------------------------
# Outbound: core -> vehicle
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, kw_only=True)
class SetMode:
    """Change the Rover mode: COMMAND_LONG DO_SET_MODE (1, mode); answered by a COMMAND_ACK."""

    mode: int
    """Rover ``custom_mode`` (use `RoverMode`)."""

    def __post_init__(self) -> None:
        if not 0 <= self.mode < 2**24:  # float32 param2 is exact up to 2**24
            raise ValueError(f"mode: must be in 0..2**24, got {self.mode!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class Arm:
    """Arm or disarm: COMMAND_LONG COMPONENT_ARM_DISARM; ``force`` skips the checks (2989 / 21196)."""

    arm: bool
    force: bool = False


@dataclass(frozen=True, slots=True, kw_only=True)
class VelocitySetpoint:
    """A GUIDED velocity target, resent at the control rate (Rover stops after 3 s without one).

    Rover turns it into a forward speed |v| (clipped to WP_SPEED) and a heading; with ``yaw_ned_rad``
    given that heading is ``yaw_ned_rad`` (type_mask 2535), without it ``atan2(east, north)`` (3559),
    which for a zero vector is *north*: give a yaw whenever the speed is near zero.
    """

    vel_east_mps: float
    """East component [m/s]."""
    vel_north_mps: float
    """North component [m/s]."""
    yaw_ned_rad: float | None = None
    """Heading to hold [rad], clockwise from north (the direction of travel); None: Rover derives it."""

    def __post_init__(self) -> None:
        _finite("vel_east_mps", self.vel_east_mps)
        _finite("vel_north_mps", self.vel_north_mps)
        _opt_finite("yaw_ned_rad", self.yaw_ned_rad)
        if math.hypot(self.vel_east_mps, self.vel_north_mps) > 100.0:
            raise ValueError(f"velocity: |v| must be <= 100 m/s, got {self.vel_east_mps!r}, {self.vel_north_mps!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class RequestMessageInterval:
    """MAV_CMD_SET_MESSAGE_INTERVAL: stream ``msg_id`` every ``interval_s`` (0 = default rate, < 0 = stop)."""

    msg_id: int
    interval_s: float

    def __post_init__(self) -> None:
        if not 0 <= self.msg_id < 2**24:
            raise ValueError(f"msg_id: must be a MAVLink message id, got {self.msg_id!r}")
        _finite("interval_s", self.interval_s)
        if self.interval_s > 60.0:
            raise ValueError(f"interval_s: ArduPilot's maximum is 60 s, got {self.interval_s!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class RequestMessage:
    """MAV_CMD_REQUEST_MESSAGE: send ``msg_id`` once (e.g. 242 HOME_POSITION, 49 GPS_GLOBAL_ORIGIN)."""

    msg_id: int

    def __post_init__(self) -> None:
        if not 0 <= self.msg_id < 2**24:
            raise ValueError(f"msg_id: must be a MAVLink message id, got {self.msg_id!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class RequestDataStream:
    """REQUEST_DATA_STREAM (legacy stream groups; no ACK): group ``stream_id`` at ``rate_hz``."""

    stream_id: int
    """MAV_DATA_STREAM: 0 ALL, 2 EXTENDED_STATUS, 6 POSITION, 10 EXTRA1, 11 EXTRA2, 12 EXTRA3."""
    rate_hz: int
    start: bool = True

    def __post_init__(self) -> None:
        _u8("stream_id", self.stream_id)
        if not 0 <= self.rate_hz <= 65535:
            raise ValueError(f"rate_hz: must be in 0..65535, got {self.rate_hz!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class Heartbeat:
    """Our own HEARTBEAT (ONBOARD_CONTROLLER, autopilot INVALID). The session sends it at 1 Hz itself."""

    system_status: int = 4
    """MAV_STATE: 4 ACTIVE; 5 CRITICAL lets a GCS see that the daemon is in trouble."""

    def __post_init__(self) -> None:
        _u8("system_status", self.system_status)


VehicleCommand = SetMode | Arm | VelocitySetpoint | RequestMessageInterval | RequestMessage | RequestDataStream | Heartbeat
"""Everything `MavlinkSession.encode` accepts."""
