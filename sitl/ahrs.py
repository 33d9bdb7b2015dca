"""The emulated autopilot's navigation solution, built from the world's GPS and compass readings.

ArduPilot's EKF3 fuses each GPS fix at its measurement time (the receiver's lag is a known parameter)
and predicts forward with the IMU. This stand-in does the same with what the SITL sensors give: the
latest fix's position (world ENU) is propagated from its measurement time ``t_s`` to now with the fix's
velocity, rotated by the heading change since the fix (what the IMU would tell it); the heading is the
latest compass yaw propagated with the gyro rate. No covariance is kept: EKF_STATUS_REPORT reports the
SITL "perfect AHRS" flags, as ArduPilot's own SITL does.

The output is ArduPilot's view (:class:`sitl.autopilot.NavState`: NED, compass yaw, clockwise turn
rate); the ENU -> NED and yaw -> compass conversions are those of :mod:`tugswarm.core.frames`,
written out inline because this runs 50 times a second per tug (tests/sitl/test_fast_paths.py checks them).

Pure.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from sitl.autopilot import NavState

__all__ = ["Ahrs", "GpsFix"]

_HORIZON_S = 1.0  # a fix older than this is no longer good enough to navigate on (no fix)
_TWO_PI = 2.0 * math.pi  # as in tugswarm.core.frames
_HALF_PI = math.pi / 2.0


class GpsFix(NamedTuple):
    """The latest raw GPS fix, kept for GPS_RAW_INT (NED, SI). A NamedTuple: one is built per fix."""

    t_s: float
    north_m: float
    east_m: float
    vel_n_mps: float
    vel_e_mps: float
    h_acc_m: float


class Ahrs:
    """Dead-reckoning navigation filter for one body (a tug autopilot or the barge tracker)."""

    __slots__ = ("gps", "_yaw_enu", "_yaw_t", "_rate_enu", "_gps_yaw_enu", "_cache_t", "_cache")

    def __init__(self) -> None:
        self.gps: GpsFix | None = None
        self._yaw_enu: float | None = None
        self._yaw_t = 0.0
        self._rate_enu = 0.0
        self._gps_yaw_enu = 0.0
        self._cache_t = math.nan
        self._cache: NavState | None = None

    def update_gps(self, t_s: float, x_m: float, y_m: float, vx_mps: float, vy_mps: float, h_acc_m: float) -> None:
        """A GPS fix measured at ``t_s`` (world ENU position and velocity)."""
        # plain floats: numpy scalars would make every later control step several times slower.
        # enu_to_ned (east, north) -> (north, east), written out: this runs for every fix of every tug
        self.gps = GpsFix(float(t_s), float(y_m), float(x_m), float(vy_mps), float(vx_mps), float(h_acc_m))
        self._gps_yaw_enu = self._yaw_at(t_s)
        self._cache_t = math.nan

    def update_compass(self, t_s: float, yaw_enu_rad: float, yaw_rate_enu_rps: float) -> None:
        """A compass heading (ENU yaw) and gyro yaw rate (CCW positive) measured at ``t_s``."""
        self._yaw_enu = float(yaw_enu_rad)
        self._yaw_t = float(t_s)
        self._rate_enu = float(yaw_rate_enu_rps)
        self._cache_t = math.nan

    def _yaw_at(self, t: float) -> float:
        if self._yaw_enu is None:
            return 0.0
        return self._yaw_enu + self._rate_enu * (t - self._yaw_t)

    @property
    def ready(self) -> bool:
        """Attitude known (a compass reading arrived)."""
        return self._yaw_enu is not None

    def nav(self, t: float) -> NavState | None:
        """The solution predicted to ``t``; None until both a compass reading and a GPS fix arrived."""
        if t == self._cache_t:
            return self._cache
        gps = self.gps
        if gps is None or self._yaw_enu is None:
            return None
        yaw_enu = self._yaw_enu + self._rate_enu * (t - self._yaw_t)  # _yaw_at(t)
        turn = yaw_enu - self._gps_yaw_enu  # ENU: CCW; in the NE plane that is a clockwise-negative turn
        c, s = math.cos(turn), math.sin(turn)
        # rotate the fix's NED velocity by the heading change (a CCW turn in ENU is -turn in NED)
        vel_n = c * gps.vel_n_mps + s * gps.vel_e_mps
        vel_e = -s * gps.vel_n_mps + c * gps.vel_e_mps
        age = t - gps.t_s
        # wrap_pi(yaw_to_compass(wrap_pi(yaw_enu))) of tugswarm.core.frames, written out (same arithmetic):
        # this runs 50 times a second per tug, and the three calls cost more than the expression
        yaw = (yaw_enu + math.pi) % _TWO_PI - math.pi
        yaw = (_HALF_PI - yaw) % _TWO_PI
        yaw = (0.0 if yaw == _TWO_PI else yaw) + math.pi
        # positional: a NamedTuple built from keywords costs more
        nav = NavState(gps.north_m + vel_n * age, gps.east_m + vel_e * age, vel_n, vel_e,
                       yaw % _TWO_PI - math.pi, -self._rate_enu, age <= _HORIZON_S)
        self._cache_t, self._cache = t, nav
        return nav
