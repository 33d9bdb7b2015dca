"""Rover's navigation modes for the emulated boat: loiter, waypoint legs and GUIDED's sub-modes.

- :class:`Loiter` is ``Rover/mode_loiter.cpp``: entered at the *stopping point* (current position plus
  the stopping distance along the velocity, ``AR_WPNav::get_stopping_location``); inside LOIT_RADIUS
  the desired speed decays to zero and the boat drifts; outside it drives back at
  ``min((d - LOIT_RADIUS) * LOIT_SPEED_GAIN, WP_SPEED)``, reversing toward a target behind it
  (LOIT_TYPE 0), slowed to 75 % at 45 deg and 50 % at 90 deg of heading error.
- :class:`WaypointNav` is a *simplified* ``AR_WPNav``: it steers to the bearing of the destination
  (no S-curves, no cross-track correction), pivots in place when the heading error exceeds
  WP_PIVOT_ANGLE, limits the speed so the boat can stop at ATC_ACCEL_MAX, and counts the leg as reached
  inside WP_RADIUS or once past the destination.
- :class:`GuidedState` is ``Rover/mode_guided.cpp`` ``update()``: WP, HeadingAndSpeed,
  TurnRateAndSpeed, Loiter and Stop sub-modes, the 3 s setpoint timeout with its STATUSTEXT, and on a
  boat loiter (hold position) where Rover loiters: on entry, after the timeout, at a reached WP.

Pure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from sitl.params import AutopilotParams
from sitl.rover_control import AttitudeControl, constrain, wrap_pi

if TYPE_CHECKING:
    from sitl.autopilot import Autopilot, NavState

__all__ = ["Loiter", "WaypointNav", "GuidedState", "GUIDED_TIMEOUT_S", "TIMEOUT_TEXT"]

GUIDED_TIMEOUT_S = 3.0
"""Rover's hard-coded guided setpoint timeout (no GUID_TIMEOUT parameter in 4.6 / 4.7-dev)."""
TIMEOUT_TEXT = "target not received last 3secs, stopping"
_SEVERITY_WARNING, _SEVERITY_INFO = 4, 6  # MAV_SEVERITY (sitl.autopilot imports this module)
_MODE_RTL = 11


def _bearing(from_ne: tuple[float, float], to_ne: tuple[float, float]) -> float:
    """NED bearing [rad] from one point to another (0 = north, clockwise)."""
    return math.atan2(to_ne[1] - from_ne[1], to_ne[0] - from_ne[0])


@dataclass(slots=True)
class Loiter:
    destination: tuple[float, float] | None = None
    desired_speed: float = 0.0
    desired_yaw: float = 0.0
    distance: float = 0.0

    def enter(self, p: AutopilotParams, nav: NavState, att: AttitudeControl) -> bool:
        if not nav.fix:
            return False
        speed = math.hypot(nav.vel_n_mps, nav.vel_e_mps)
        north, east = nav.north_m, nav.east_m
        if speed > 0.0:
            stop = att.stopping_distance(p, speed)
            north += nav.vel_n_mps / speed * stop
            east += nav.vel_e_mps / speed * stop
        self.destination = (north, east)
        self.desired_speed = att.forward_speed(nav.yaw_rad, nav.vel_n_mps, nav.vel_e_mps)
        self.desired_yaw = nav.yaw_rad
        return True

    def update(self, ap: Autopilot, p: AutopilotParams, nav: NavState, t: float, dt: float) -> None:
        assert self.destination is not None
        here = (nav.north_m, nav.east_m)
        self.distance = math.dist(here, self.destination)
        if self.distance <= p.loit_radius_m:
            self.desired_speed = ap.attitude.desired_speed_accel_limited(p, t, 0.0, dt)
        else:
            self.desired_speed = min((self.distance - p.loit_radius_m) * p.loit_speed_gain, p.wp_speed_mps)
            self.desired_yaw = _bearing(here, self.destination)
            error = wrap_pi(self.desired_yaw - nav.yaw_rad)
            if (abs(error) > math.pi / 2 and p.loit_type == 0) or p.loit_type == 2:
                self.desired_yaw = wrap_pi(self.desired_yaw + math.pi)
                error = wrap_pi(self.desired_yaw - nav.yaw_rad)
                self.desired_speed = -self.desired_speed
            self.desired_speed *= 1.0 - constrain(abs(error) / (math.pi / 2), 0.0, 1.0) * 0.5
        ap.calc_steering_to_heading(p, nav, t, dt, self.desired_yaw)
        ap.calc_throttle(p, nav, t, dt, self.desired_speed)

    def report(self) -> tuple[float, float, float]:
        yaw_deg = math.degrees(self.desired_yaw)
        return yaw_deg, yaw_deg, self.distance


@dataclass(slots=True)
class WaypointNav:
    destination: tuple[float, float] | None = None
    origin: tuple[float, float] | None = None
    speed_max: float = 0.0
    reached: bool = False
    distance: float = 0.0
    bearing: float = 0.0

    def init(self, p: AutopilotParams) -> None:
        self.destination = None
        self.speed_max = p.wp_speed_mps
        self.reached = False

    def set_destination(self, ne: tuple[float, float], origin: tuple[float, float] | None = None) -> None:
        self.destination = ne
        self.origin = origin
        self.reached = False

    def set_speed_max(self, speed_mps: float) -> bool:
        if not speed_mps > 0.0:
            return False
        self.speed_max = speed_mps
        return True

    def update(self, ap: Autopilot, p: AutopilotParams, nav: NavState, t: float, dt: float) -> bool:
        """Drive the leg one step; returns True once the destination counts as reached."""
        assert self.destination is not None
        here = (nav.north_m, nav.east_m)
        if self.origin is None:
            self.origin = here
        self.distance = math.dist(here, self.destination)
        self.bearing = _bearing(here, self.destination)
        leg = (self.destination[0] - self.origin[0], self.destination[1] - self.origin[1])
        past = (here[0] - self.destination[0]) * leg[0] + (here[1] - self.destination[1]) * leg[1] > 0.0
        if self.distance <= p.wp_radius_m or past:
            self.reached = True
            return True
        speed = self.speed_max
        if p.accel_max_mps2 > 0.0:
            speed = min(speed, math.sqrt(2.0 * p.accel_max_mps2 * self.distance))
        pivot = abs(wrap_pi(self.bearing - nav.yaw_rad)) > p.pivot_angle_rad > 0.0
        if pivot:
            speed = 0.0
            rate = ap.attitude.turn_rate_from_heading(p, self.bearing, nav.yaw_rad, p.pivot_rate_rad_s)
            ap.calc_steering_from_turn_rate(p, nav, t, dt, rate)
        else:
            ap.calc_steering_to_heading(p, nav, t, dt, self.bearing)
        ap.calc_throttle(p, nav, t, dt, speed)
        return False

    def report(self) -> tuple[float, float, float]:
        bearing_deg = math.degrees(self.bearing)
        return bearing_deg, bearing_deg, self.distance


@dataclass(slots=True)
class GuidedState:
    submode: str = "stop"
    """One of "wp", "heading_speed", "turn_rate_speed", "loiter", "stop"."""
    have_attitude_target: bool = False
    des_att_t: float = 0.0
    desired_yaw_rad: float = 0.0
    desired_yaw_rate_rad_s: float = 0.0
    desired_speed_mps: float = 0.0

    def reset(self) -> None:
        self.submode = "stop"
        self.have_attitude_target = False

    def set_heading_and_speed(self, t: float, heading_rad: float, speed_mps: float) -> None:
        self.submode = "heading_speed"
        self.des_att_t = t
        self.desired_yaw_rad = heading_rad
        self.desired_speed_mps = speed_mps
        self.have_attitude_target = True

    def set_turn_rate_and_speed(self, t: float, rate_rad_s: float, speed_mps: float) -> None:
        self.submode = "turn_rate_speed"
        self.des_att_t = t
        self.desired_yaw_rate_rad_s = rate_rad_s
        self.desired_speed_mps = speed_mps
        self.have_attitude_target = True

    def _loiter_or_stop(self, ap: Autopilot, p: AutopilotParams, nav: NavState, t: float, dt: float) -> None:
        # "we have reached the destination so stay here": a boat loiters, anything else stops
        if ap.is_boat and ap.loiter.enter(p, nav, ap.attitude):
            self.submode = "loiter"
            ap.loiter.update(ap, p, nav, t, dt)
        else:
            self.submode = "stop"
            ap.stop_vehicle(p, nav, t, dt)

    def update(self, ap: Autopilot, p: AutopilotParams, nav: NavState, t: float, dt: float) -> None:
        if self.submode == "wp":
            if not ap.wp.reached:
                if ap.wp.update(ap, p, nav, t, dt):
                    ap.events.append("wp_reached")
                    if ap.mode == _MODE_RTL:
                        ap.text(_SEVERITY_INFO, "Reached destination")
            else:
                self._loiter_or_stop(ap, p, nav, t, dt)
        elif self.submode in ("heading_speed", "turn_rate_speed"):
            if self.have_attitude_target and t - self.des_att_t > GUIDED_TIMEOUT_S:
                ap.text(_SEVERITY_WARNING, TIMEOUT_TEXT)
                self.have_attitude_target = False
            if not self.have_attitude_target:
                self._loiter_or_stop(ap, p, nav, t, dt)
            elif self.submode == "heading_speed":
                ap.calc_steering_to_heading(p, nav, t, dt, self.desired_yaw_rad)
                ap.calc_throttle(p, nav, t, dt, self.desired_speed_mps)
            else:
                ap.calc_steering_from_turn_rate(p, nav, t, dt, self.desired_yaw_rate_rad_s)
                ap.calc_throttle(p, nav, t, dt, self.desired_speed_mps)
        elif self.submode == "loiter":
            ap.loiter.update(ap, p, nav, t, dt)
        else:
            ap.stop_vehicle(p, nav, t, dt)
