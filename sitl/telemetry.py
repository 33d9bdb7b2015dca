"""MAVLink messages the emulated Rover sends, filled the way ArduPilot fills them (reference §3.3).

Each builder turns the autopilot's state into one pymavlink message object (no bytes yet: the vehicle
packs them with its own sequence numbers) or returns None when ArduPilot would not send it
(LOCAL_POSITION_NED before the EKF origin, POSITION_TARGET_GLOBAL_INT without a desired location,
NAV_CONTROLLER_OUTPUT outside autopilot modes, HOME_POSITION before home is set, ...).

Scaled integers are produced here and only here on the SITL side: degE7, mm, cm/s, cdeg, ms since boot.
Geodetic positions use the *fleet* origin through :mod:`tugswarm.core.frames`.

Pure: pymavlink message classes are plain data; nothing is sent.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sitl.ahrs import Ahrs
from sitl.autopilot import Autopilot, Mode
from tugswarm.core.frames import GeoOrigin, enu_to_geodetic, geodetic_to_enu

__all__ = ["Geo", "TelemetryContext", "BUILDERS", "FLIGHT_SW_VERSION", "CAPABILITIES", "banner_lines"]

FLIGHT_SW_VERSION = (4 << 24) | (6 << 16) | (2 << 8) | 255
"""4.6.2 OFFICIAL: the Rover release whose MAVLink behaviour (SYSID_THISMAV, SRn_*, no SET_MODE ack) is emulated."""
CUSTOM_VERSION = b"00000000"
"""No git hash exists for an emulator; zeros rather than a made-up hash."""
CAPABILITIES = 1 | 2 | 4 | 8 | 64 | 128 | 256 | 8192 | 16384 | 32768
"""MISSION_FLOAT, PARAM_FLOAT, MISSION_INT, COMMAND_INT, SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED,
SET_POSITION_TARGET_GLOBAL_INT, MAVLINK2, MISSION_FENCE, MISSION_RALLY. Not FTP (32): not implemented."""

_GYRO, _ACCEL, _MAG, _GPS, _MOTORS, _AHRS, _BATTERY, _PREARM = 1, 2, 4, 32, 0x8000, 0x200000, 0x2000000, 0x10000000
_GEOFENCE = 0x100000
EKF_FLAGS_OK = 0x37F
"""ATTITUDE|VEL_HORIZ|VEL_VERT|POS_HORIZ_REL|POS_HORIZ_ABS|POS_VERT_ABS|POS_VERT_AGL|PRED_POS_HORIZ_REL|ABS (SITL AHRS)."""
EKF_FLAGS_NO_GPS = 0x1 | 0x80
"""Attitude only, constant-position mode: what EKF3 reports before its first GPS fix."""
_BATTERY_MV = 12600


def banner_lines(sysid: int, tracker: bool) -> list[str]:
    """send_banner(): firmware line first, then board lines (sent on PARAM_REQUEST_LIST)."""
    what = "barge tracker" if tracker else "boat (FRAME_CLASS 2, skid steering)"
    return [f"ArduRover V4.6.2 ({CUSTOM_VERSION.decode()})", f"tugswarm SITL {what}, sysid {sysid}"]


class Geo:
    """Fleet-plane (north, east) metres <-> WGS-84, as :mod:`tugswarm.core.frames` defines them, made fast.

    ``frames.enu_to_geodetic`` (pymap3d, exact) costs about 0.2 ms per call on this machine, and the
    SITL needs one per GPS_RAW_INT, GLOBAL_POSITION_INT, HOME_POSITION... and per GLOBAL_INT
    setpoint. So at construction both directions of the frames.py mapping are sampled on a grid over
    +-``radius_m`` and fitted by cubic polynomials; the fit is then checked against frames.py at
    random points and must agree to 1 mm (it does to about 0.3 mm at 2 km; a degE7 step is 11 mm).
    Points farther out than ``radius_m`` go through frames.py itself.

    Raises:
        ValueError: the fit does not reproduce frames.py to 1 mm (never expected; it names the error).
    """

    __slots__ = ("origin", "radius_m", "_fwd_lat", "_fwd_lon", "_inv_x", "_inv_y", "_scale_lat", "_scale_lon")

    def __init__(self, origin: GeoOrigin, radius_m: float = 2000.0) -> None:
        self.origin = origin
        self.radius_m = radius_m
        grid = np.linspace(-radius_m, radius_m, 9)
        xs, ys = (a.ravel() for a in np.meshgrid(grid, grid))
        ll = np.array([enu_to_geodetic(float(x), float(y), origin) for x, y in zip(xs, ys, strict=True)])
        dlat, dlon = ll[:, 0] - origin.lat_deg, ll[:, 1] - origin.lon_deg
        self._scale_lat, self._scale_lon = float(np.abs(dlat).max()), float(np.abs(dlon).max())
        fwd = _cubic_basis(xs / radius_m, ys / radius_m)
        self._fwd_lat = tuple(map(float, np.linalg.lstsq(fwd, dlat, rcond=None)[0]))
        self._fwd_lon = tuple(map(float, np.linalg.lstsq(fwd, dlon, rcond=None)[0]))
        inv = _cubic_basis(dlat / self._scale_lat, dlon / self._scale_lon)
        self._inv_x = tuple(map(float, np.linalg.lstsq(inv, xs, rcond=None)[0]))
        self._inv_y = tuple(map(float, np.linalg.lstsq(inv, ys, rcond=None)[0]))
        for f in (0.13, 0.5, 0.77, 1.0):
            x, y = f * radius_m, -0.61 * f * radius_m
            lat, lon = self.latlon(y, x)
            east, north = geodetic_to_enu(lat, lon, origin)
            north2, east2 = self.to_ne(*enu_to_geodetic(x, y, origin))
            error = max(math.hypot(east - x, north - y), math.hypot(east2 - x, north2 - y))
            if error > 1e-3:
                raise ValueError(f"radius_m: the local geodetic fit is off by {error:.4f} m at {f * radius_m:.0f} m")

    def latlon(self, north_m: float, east_m: float) -> tuple[float, float]:
        """WGS-84 latitude, longitude [deg] of a fleet-plane point."""
        r = self.radius_m
        if abs(north_m) > r or abs(east_m) > r:
            return enu_to_geodetic(east_m, north_m, self.origin)
        a, b = east_m / r, north_m / r
        return self.origin.lat_deg + _cubic(self._fwd_lat, a, b), self.origin.lon_deg + _cubic(self._fwd_lon, a, b)

    def latlon_e7(self, north_m: float, east_m: float) -> tuple[int, int]:
        lat, lon = self.latlon(north_m, east_m)
        return round(lat * 1e7), round(lon * 1e7)

    def to_ne(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """Fleet-plane (north, east) [m] of a WGS-84 point."""
        a = (lat_deg - self.origin.lat_deg) / self._scale_lat
        b = (lon_deg - self.origin.lon_deg) / self._scale_lon
        if abs(a) > 1.0 or abs(b) > 1.0:
            east, north = geodetic_to_enu(lat_deg, lon_deg, self.origin)
            return north, east
        return _cubic(self._inv_y, a, b), _cubic(self._inv_x, a, b)

    @property
    def alt_mm(self) -> int:
        return round(self.origin.alt_m * 1000.0)


def _cubic_basis(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.column_stack([np.ones_like(a), a, b, a * a, a * b, b * b, a ** 3, a * a * b, a * b * b, b ** 3])


def _cubic(c: tuple[float, ...], a: float, b: float) -> float:
    return (c[0] + a * (c[1] + a * (c[3] + a * c[6]) + b * (c[4] + a * c[7]))
            + b * (c[2] + b * (c[5] + b * c[9] + a * c[8])))


@dataclass(slots=True)
class TelemetryContext:
    """What the builders read besides the autopilot."""

    mav: object
    """The vehicle's pymavlink MAVLink object (used only for its ``*_encode`` constructors)."""
    ap: Autopilot
    ahrs: Ahrs
    geo: Geo
    tracker: bool
    attached: bool = False
    unix_epoch_s: float = 0.0
    """Wall-clock time (Unix seconds) at sim time 0, for SYSTEM_TIME; an input, never read here."""


def _boot_ms(c: TelemetryContext) -> int:
    return int(c.ap.time_boot_s * 1000.0) & 0xFFFFFFFF


def _cdeg(yaw_rad: float) -> int:
    return round(math.degrees(yaw_rad) * 100.0) % 36000


def heartbeat(c: TelemetryContext):
    ap = c.ap
    return c.mav.heartbeat_encode(11, 3, ap.base_mode, int(ap.mode), ap.system_status, 3)


def sys_status(c: TelemetryContext):
    ap = c.ap
    if ap.mode == Mode.INITIALISING:
        return None  # only sent after vehicle init
    present = _GYRO | _ACCEL | _MAG | _GPS | _AHRS | _BATTERY | _PREARM | (0 if c.tracker else _MOTORS)
    enabled = present & ~_MOTORS | (_MOTORS if ap.armed else 0)
    # ArduPilot sets the GEOFENCE health bit whenever the fence has not failed, fence or no fence
    # (MAVProxy's fence module announces "fence breach" when it is missing)
    health = _GYRO | _ACCEL | _MAG | _BATTERY | _GEOFENCE | (_MOTORS if not c.tracker else 0)
    if ap.nav is not None and ap.nav.fix:
        health |= _GPS
    if ap.ekf_origin_ne is not None:
        health |= _AHRS
    if ap.prearm_ok:
        health |= _PREARM
    return c.mav.sys_status_encode(present, enabled, health, 100, _BATTERY_MV, -1, -1, 0, 0, 0, 0, 0, 0)


def gps_raw_int(c: TelemetryContext):
    fix = c.ahrs.gps
    boot_us = int(c.ap.time_boot_s * 1e6)
    if fix is None:
        return c.mav.gps_raw_int_encode(boot_us, 1, 0, 0, 0, 65535, 65535, 0, 65535, 0)
    lat, lon = c.geo.latlon_e7(fix.north_m, fix.east_m)
    speed = math.hypot(fix.vel_n_mps, fix.vel_e_mps)
    cog = _cdeg(math.atan2(fix.vel_e_mps, fix.vel_n_mps)) if speed > 0.0 else 0
    h_acc_mm = round(fix.h_acc_m * 1000.0)
    return c.mav.gps_raw_int_encode(boot_us, 3, lat, lon, c.geo.alt_mm, 80, 120, round(speed * 100.0), cog, 16,
                                    c.geo.alt_mm, h_acc_mm, 2 * h_acc_mm, 20, 0, 0)


def global_position_int(c: TelemetryContext):
    nav = c.ap.nav
    if nav is None:
        return c.mav.global_position_int_encode(_boot_ms(c), 0, 0, 0, 0, 0, 0, 0, 65535)
    lat, lon = c.geo.latlon_e7(nav.north_m, nav.east_m)
    return c.mav.global_position_int_encode(_boot_ms(c), lat, lon, c.geo.alt_mm, 0, round(nav.vel_n_mps * 100.0),
                                            round(nav.vel_e_mps * 100.0), 0, _cdeg(nav.yaw_rad))


def attitude(c: TelemetryContext):
    nav = c.ap.nav
    yaw, rate = (nav.yaw_rad, nav.yaw_rate_rad_s) if nav is not None else (0.0, 0.0)
    return c.mav.attitude_encode(_boot_ms(c), 0.0, 0.0, yaw, 0.0, 0.0, rate)


def vfr_hud(c: TelemetryContext):
    nav = c.ap.nav
    if nav is None:
        return c.mav.vfr_hud_encode(0.0, 0.0, 0, 0, c.geo.origin.alt_m, 0.0)
    speed = math.hypot(nav.vel_n_mps, nav.vel_e_mps)
    heading = int(math.degrees(nav.yaw_rad) % 360.0) % 360
    throttle = round(abs(c.ap.motors.throttle_pct))
    return c.mav.vfr_hud_encode(speed, speed, heading, throttle, c.geo.origin.alt_m, 0.0)


def local_position_ned(c: TelemetryContext):
    ap = c.ap
    if ap.ekf_origin_ne is None or ap.nav is None:
        return None
    nav = ap.nav
    return c.mav.local_position_ned_encode(_boot_ms(c), nav.north_m - ap.ekf_origin_ne[0],
                                           nav.east_m - ap.ekf_origin_ne[1], 0.0, nav.vel_n_mps, nav.vel_e_mps, 0.0)


def home_position(c: TelemetryContext):
    ap = c.ap
    if ap.home_ne is None or ap.ekf_origin_ne is None:
        return None
    lat, lon = c.geo.latlon_e7(*ap.home_ne)
    x, y = ap.home_ne[0] - ap.ekf_origin_ne[0], ap.home_ne[1] - ap.ekf_origin_ne[1]
    return c.mav.home_position_encode(lat, lon, c.geo.alt_mm, x, y, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                      int(c.ap.time_boot_s * 1e6))


def gps_global_origin(c: TelemetryContext):
    ap = c.ap
    if ap.ekf_origin_ne is None:
        return None
    lat, lon = c.geo.latlon_e7(*ap.ekf_origin_ne)
    return c.mav.gps_global_origin_encode(lat, lon, c.geo.alt_mm, int(c.ap.time_boot_s * 1e6))


def system_time(c: TelemetryContext):
    unix_us = int((c.unix_epoch_s + c.ap.t) * 1e6) if c.unix_epoch_s > 0.0 else 0
    return c.mav.system_time_encode(unix_us, _boot_ms(c))


def ekf_status_report(c: TelemetryContext):
    flags = EKF_FLAGS_OK if c.ap.ekf_origin_ne is not None else EKF_FLAGS_NO_GPS
    return c.mav.ekf_status_report_encode(flags, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def autopilot_version(c: TelemetryContext):
    uid = 0x7475_6700_0000_0000 | c.ap.p.sysid  # "tug" + sysid: stable and unique per fleet
    zeros = [0] * 8
    return c.mav.autopilot_version_encode(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, list(CUSTOM_VERSION), zeros,
                                          zeros, 0, 0, uid)


def servo_output_raw(c: TelemetryContext):
    if c.tracker:
        return None
    m = c.ap.motors
    pwm = (lambda out: round(1500 + 500 * out))
    return c.mav.servo_output_raw_encode(int(c.ap.time_boot_s * 1e6) & 0xFFFFFFFF, 0, pwm(m.left), 0, pwm(m.right),
                                         0, 0, 0, 0, 0)


def nav_controller_output(c: TelemetryContext):
    ap = c.ap
    if ap.mode not in (Mode.GUIDED, Mode.LOITER, Mode.RTL):
        return None
    nav_bearing, target_bearing, dist = ap.nav_output()
    return c.mav.nav_controller_output_encode(0.0, 0.0, round(nav_bearing), round(target_bearing),
                                              min(round(dist), 65535), 0.0, 0.0, 0.0)


def position_target_global_int(c: TelemetryContext):
    target = c.ap.desired_location()
    if target is None:
        return None
    lat, lon = c.geo.latlon_e7(*target)
    mask = 0xF000 | 8 | 16 | 32 | 64 | 128 | 256 | 1024 | 2048
    return c.mav.position_target_global_int_encode(_boot_ms(c), 0, mask, lat, lon, c.geo.origin.alt_m,
                                                   0, 0, 0, 0, 0, 0, 0, 0)


def extended_sys_state(c: TelemetryContext):
    return c.mav.extended_sys_state_encode(0, 0)


def ts_attach(c: TelemetryContext):
    if c.tracker:
        return None
    return c.mav.named_value_int_encode(_boot_ms(c), b"TS_ATTACH", 1 if c.attached else 0)


BUILDERS: dict[str, Callable[[TelemetryContext], object | None]] = {
    "HEARTBEAT": heartbeat,
    "SYS_STATUS": sys_status,
    "GPS_RAW_INT": gps_raw_int,
    "GLOBAL_POSITION_INT": global_position_int,
    "ATTITUDE": attitude,
    "VFR_HUD": vfr_hud,
    "LOCAL_POSITION_NED": local_position_ned,
    "HOME_POSITION": home_position,
    "GPS_GLOBAL_ORIGIN": gps_global_origin,
    "SYSTEM_TIME": system_time,
    "EKF_STATUS_REPORT": ekf_status_report,
    "AUTOPILOT_VERSION": autopilot_version,
    "SERVO_OUTPUT_RAW": servo_output_raw,
    "NAV_CONTROLLER_OUTPUT": nav_controller_output,
    "POSITION_TARGET_GLOBAL_INT": position_target_global_int,
    "EXTENDED_SYS_STATE": extended_sys_state,
    "NAMED_VALUE_INT": ts_attach,
}
"""Every message the vehicle can emit on its own, by MAVLink name."""
