"""The one world frame and the conversions at its boundary.

World frame: a local East-North-Up tangent plane at the fleet origin. ``x`` east and ``y`` north in
metres, yaw counter-clockwise from +x in radians. Every position inside the core and the SITL world is
in this frame; the conversions below are the only way in or out:

- geodetic (WGS-84 latitude/longitude in degrees) <-> ENU, through pymap3d with the *fleet* origin,
  never an autopilot's own EKF origin (each boat has its own, see the ArduPilot reference §3.3);
- NED (MAVLink's local frame and velocity convention: x north, y east) <-> ENU;
- compass heading (clockwise from north, what MAVLink's ``hdg``/ATTITUDE.yaw carry) <-> ENU yaw;
- world <-> barge body frame, where the field is evaluated.

Pure: numpy, math and pymap3d only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d

__all__ = [
    "GeoOrigin",
    "geodetic_to_enu",
    "enu_to_geodetic",
    "ned_to_enu",
    "enu_to_ned",
    "compass_to_yaw",
    "yaw_to_compass",
    "wrap_pi",
    "wrap_two_pi",
    "rotation",
    "world_to_body",
    "body_to_world",
    "rotate",
]

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class GeoOrigin:
    """The fleet origin: where the world frame's tangent plane touches the ellipsoid."""

    lat_deg: float
    """Latitude [deg, WGS-84], -90..90."""
    lon_deg: float
    """Longitude [deg, WGS-84], -180..180."""
    alt_m: float = 0.0
    """Height above the ellipsoid [m]; the plane's z = 0."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat_deg) and -90.0 <= self.lat_deg <= 90.0):
            raise ValueError(f"lat_deg: must be a finite latitude in [-90, 90], got {self.lat_deg!r}")
        if not (math.isfinite(self.lon_deg) and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"lon_deg: must be a finite longitude in [-180, 180], got {self.lon_deg!r}")
        if not math.isfinite(self.alt_m):
            raise ValueError(f"alt_m: must be finite, got {self.alt_m!r}")


_ORIGIN_ENU: dict[GeoOrigin, tuple] = {}  # origin -> (its ECEF, cos lon0, sin lon0, cos lat0, sin lat0)
_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")  # geodetic2ecef's default ellipsoid
_cos, _sin, _radians = pymap3d.mathfun.cos, pymap3d.mathfun.sin, pymap3d.mathfun.radians  # the functions uvw2enu uses


def geodetic_to_enu(lat_deg: float, lon_deg: float, origin: GeoOrigin, alt_m: float | None = None) -> tuple[float, float]:
    """Latitude/longitude to world (x east, y north) [m]. Altitude defaults to the origin's (boats float).

    ``pymap3d.geodetic2enu``, step by step with pymap3d's own functions: both points to ECEF, the
    difference rotated into the origin's ENU (``uvw2enu``'s arithmetic). What depends on the origin
    alone is computed once per origin (every own position comes here): its ECEF and the sines and
    cosines ``uvw2enu`` takes of its latitude and longitude (pymap3d's numpy functions, so the same
    numbers); the WGS-84 ellipsoid ``geodetic2ecef`` builds on every call without one is built once.
    The same operations in the same order: the same floats (tests/core/test_frames.py).
    """
    o = _ORIGIN_ENU.get(origin)
    if o is None:
        lat0, lon0 = _radians(origin.lat_deg), _radians(origin.lon_deg)
        o = _ORIGIN_ENU[origin] = (pymap3d.geodetic2ecef(origin.lat_deg, origin.lon_deg, origin.alt_m),
                                   _cos(lon0), _sin(lon0), _cos(lat0), _sin(lat0))
    (ox, oy, oz), cos_lon0, sin_lon0, cos_lat0, sin_lat0 = o
    x, y, z = pymap3d.geodetic2ecef(lat_deg, lon_deg, origin.alt_m if alt_m is None else alt_m, ell=_WGS84)
    u, v, w = x - ox, y - oy, z - oz
    t = cos_lon0 * u + sin_lon0 * v  # uvw2enu (its Up is not needed)
    east = -sin_lon0 * u + cos_lon0 * v
    north = -sin_lat0 * t + cos_lat0 * w
    return float(east), float(north)


def enu_to_geodetic(x_m: float, y_m: float, origin: GeoOrigin) -> tuple[float, float]:
    """World (x east, y north) [m] on the tangent plane (z = 0) to latitude/longitude [deg]."""
    lat, lon, _alt = pymap3d.enu2geodetic(x_m, y_m, 0.0, origin.lat_deg, origin.lon_deg, origin.alt_m)
    return float(lat), float(lon)


def ned_to_enu(north: float, east: float) -> tuple[float, float]:
    """A NED horizontal vector (north, east) to ENU (east, north)."""
    return east, north


def enu_to_ned(east: float, north: float) -> tuple[float, float]:
    """An ENU horizontal vector (east, north) to NED (north, east)."""
    return north, east


def wrap_pi(angle_rad: float) -> float:
    """Wrap to [-pi, pi)."""
    return (angle_rad + math.pi) % _TWO_PI - math.pi


def wrap_two_pi(angle_rad: float) -> float:
    """Wrap to [0, 2 pi)."""
    wrapped = angle_rad % _TWO_PI
    return 0.0 if wrapped == _TWO_PI else wrapped


def compass_to_yaw(heading_rad: float) -> float:
    """Compass heading (clockwise from north; = NED yaw) to ENU yaw (CCW from east), in [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - heading_rad)


def yaw_to_compass(yaw_rad: float) -> float:
    """ENU yaw (CCW from east) to compass heading (clockwise from north; = NED yaw), in [0, 2 pi)."""
    return wrap_two_pi(math.pi / 2.0 - yaw_rad)


def rotation(yaw_rad: float) -> np.ndarray:
    """The 2x2 matrix rotating body-frame vectors into the world frame."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s], [s, c]])


def rotate(vectors: np.ndarray, yaw_rad: float) -> np.ndarray:
    """Rotate vectors of shape (..., 2) by ``yaw_rad`` (counter-clockwise)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    v = np.asarray(vectors, dtype=float)
    out = np.empty_like(v)
    out[..., 0] = c * v[..., 0] - s * v[..., 1]
    out[..., 1] = s * v[..., 0] + c * v[..., 1]
    return out


def world_to_body(points: np.ndarray, body_position: np.ndarray, body_yaw_rad: float) -> np.ndarray:
    """World points (..., 2) into a body frame: ``r = R(-psi) (p - p_body)``."""
    return rotate(np.asarray(points, dtype=float) - np.asarray(body_position, dtype=float), -body_yaw_rad)


def body_to_world(points: np.ndarray, body_position: np.ndarray, body_yaw_rad: float) -> np.ndarray:
    """Body-frame points (..., 2) into the world frame: ``p = p_body + R(psi) r``."""
    return rotate(points, body_yaw_rad) + np.asarray(body_position, dtype=float)
