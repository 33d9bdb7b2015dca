"""One emulated ArduPilot Rover boat autopilot (FRAME_CLASS 2, skid steering), without any MAVLink.

What it emulates, following ``../shared/reference/ardupilot-mavlink.md`` and Rover's source:

- boot in INITIALISING (16), then INITIAL_MODE (HOLD here); the EKF origin and home are set at the
  first GPS fix after boot (STATUSTEXT "EKF3 IMU0 origin set"); while disarmed, home follows the boat
  when it drifts more than 0.5 m (``Rover/commands.cpp`` update_home, DISTANCE_HOME_MINCHANGE);
- modes with Rover's numbers: MANUAL, ACRO, STEERING (no RC exists, so sticks are centred: MANUAL
  outputs zero, ACRO/STEERING stop the boat), HOLD (motors stopped and steering centred: a boat in HOLD
  drifts, ``Rover/mode_hold.cpp``), LOITER (holds position, ``mode_loiter.cpp``), GUIDED (sub-modes in
  :mod:`sitl.autopilot_nav`), RTL (to home, then loiter); AUTO, SMART_RTL, FOLLOW, SIMPLE, CIRCLE and
  DOCK exist but are refused ("Flight mode change failed") because they are not emulated;
- arming and disarming with pre-arm checks and their STATUSTEXTs, ``force`` skipping them;
- every loop: the mode's update, then ArduPilot's cascade and skid-steer mixer
  (:mod:`sitl.rover_control`), giving left/right motor commands in [-1, 1] for the world.

Internally it works like ArduPilot: NED, yaw clockwise from north, turn rate clockwise positive.
Positions are metres (north, east) in the fleet's tangent plane; conversion to and from the world
(ENU) and geodetic coordinates happens outside (:mod:`sitl.sim`, :mod:`sitl.vehicle`).

Pure: time is the ``t`` argument; nothing here reads a clock, a socket or a random source.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

from sitl.autopilot_nav import GuidedState, Loiter, WaypointNav
from sitl.params import AutopilotParams, ParamTable
from sitl.rover_control import AttitudeControl, Motors

__all__ = [
    "Mode",
    "NavState",
    "Autopilot",
    "SEVERITY_CRITICAL",
    "SEVERITY_WARNING",
    "SEVERITY_NOTICE",
    "SEVERITY_INFO",
    "EMULATED_MODES",
]

SEVERITY_CRITICAL = 2
SEVERITY_WARNING = 4
SEVERITY_NOTICE = 5
SEVERITY_INFO = 6

_HOME_MINCHANGE_M = 0.5
_HOME_UPDATE_PERIOD_S = 1.0


class Mode(IntEnum):
    """Rover ``custom_mode`` numbers (``Rover/mode.h``)."""

    MANUAL = 0
    ACRO = 1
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


EMULATED_MODES = frozenset({Mode.MANUAL, Mode.ACRO, Mode.STEERING, Mode.HOLD, Mode.LOITER, Mode.GUIDED, Mode.RTL})
_MANUAL_INPUT = frozenset({Mode.MANUAL, Mode.ACRO, Mode.STEERING, Mode.INITIALISING})
_AUTOPILOT = frozenset({Mode.AUTO, Mode.GUIDED, Mode.RTL, Mode.SMART_RTL, Mode.LOITER, Mode.FOLLOW, Mode.CIRCLE,
                        Mode.DOCK})
_NOT_ARMABLE = frozenset({Mode.RTL, Mode.SMART_RTL, Mode.INITIALISING})
_NEEDS_POSITION = _AUTOPILOT
_NEEDS_VELOCITY = frozenset({Mode.ACRO, Mode.STEERING})
# Enum member lookups (Mode.HOLD) cost a descriptor call each; the 50 Hz loop compares against these
_INITIALISING, _LOITER = Mode.INITIALISING, Mode.LOITER
_HOLD_OR_MANUAL = frozenset({Mode.HOLD, Mode.MANUAL})
_ACRO_OR_STEERING = frozenset({Mode.ACRO, Mode.STEERING})
_GUIDED_OR_RTL = frozenset({Mode.GUIDED, Mode.RTL})


class NavState(NamedTuple):
    """What the autopilot's AHRS/EKF knows (ArduPilot's view: NED, compass yaw).

    An immutable NamedTuple rather than a frozen dataclass: one is built per autopilot loop (50 Hz per
    tug) and a frozen dataclass costs several times more to construct.
    """

    north_m: float
    """Position north of the fleet origin [m]."""
    east_m: float
    """Position east of the fleet origin [m]."""
    vel_n_mps: float = 0.0
    """Ground velocity north [m/s]."""
    vel_e_mps: float = 0.0
    """Ground velocity east [m/s]."""
    yaw_rad: float = 0.0
    """Heading: NED yaw, clockwise from north [rad]."""
    yaw_rate_rad_s: float = 0.0
    """Earth-frame yaw rate, clockwise positive [rad/s]."""
    fix: bool = True
    """GPS has a 3D fix (position is usable)."""


class Autopilot:
    """The emulated Rover. Feed :meth:`update_nav`, call :meth:`step` every physics step.

    Args:
        params: the vehicle's parameter table (shared with the MAVLink side, which serves it).
        boot_s: how long INITIALISING lasts after the first step [s].
        tracker: emulate the barge's pose tracker instead of a tug (HOLD only, never armed).
    """

    def __init__(self, params: ParamTable, boot_s: float = 1.0, tracker: bool = False) -> None:
        self.params = params
        self.boot_s = boot_s
        self.tracker = tracker
        """A barge pose tracker: boots into HOLD, never arms, never changes mode."""
        self.mode = Mode.INITIALISING
        self.armed = False
        self.nav: NavState | None = None
        self.t_boot: float | None = None
        """Sim time of the first step (time_boot_ms counts from here)."""
        self.t = 0.0
        self.ekf_origin_ne: tuple[float, float] | None = None
        self.home_ne: tuple[float, float] | None = None
        self._home_checked_t = -math.inf
        self.attitude = AttitudeControl()
        self.motors = Motors()
        self.loiter = Loiter()
        self.wp = WaypointNav()
        self.guided = GuidedState()
        self.statustexts: list[tuple[int, str]] = []
        """Outbox of (MAV_SEVERITY, text); the MAVLink side drains it."""
        self.events: list[str] = []
        """Outbox of "home" / "origin" changes (ArduPilot then sends HOME_POSITION / GPS_GLOBAL_ORIGIN)."""

    # ----------------------------------------------------------------- inputs
    @property
    def p(self) -> AutopilotParams:
        return self.params.autopilot_params()

    def update_nav(self, nav: NavState) -> None:
        """A new AHRS/EKF solution (the SITL feeds its GPS and compass models through here)."""
        self.nav = nav

    def text(self, severity: int, text: str) -> None:
        self.statustexts.append((severity, text[:50]))

    @property
    def time_boot_s(self) -> float:
        return 0.0 if self.t_boot is None else self.t - self.t_boot

    @property
    def is_boat(self) -> bool:
        return self.p.frame_class == 2

    @property
    def position_ok(self) -> bool:
        """ekf_position_ok(): an origin and a usable horizontal position."""
        return self.ekf_origin_ne is not None and self.nav is not None and self.nav.fix

    # ----------------------------------------------------------- mode and arming
    def set_mode(self, number: int) -> bool:
        """Rover::set_mode; False (with "Flight mode change failed") if unknown or refused."""
        try:
            mode = Mode(number)
        except ValueError:
            return False
        if mode == self.mode:
            return True
        ok = mode in EMULATED_MODES and (not self.tracker or mode == Mode.HOLD)
        if ok and self.armed:  # Mode::enter skips the checks while disarmed
            ok = not (mode in _NEEDS_POSITION and not self.position_ok)
            ok = ok and not (mode in _NEEDS_VELOCITY and not self.position_ok)
        if ok:
            ok = self._enter(mode)
        if not ok:
            self.text(SEVERITY_WARNING, "Flight mode change failed")
            return False
        self.mode = mode
        return True

    def _enter(self, mode: Mode) -> bool:
        nav = self.nav
        if mode == Mode.LOITER:
            return nav is not None and self.loiter.enter(self.p, nav, self.attitude)
        if mode == Mode.GUIDED:
            self.wp.init(self.p)
            self.guided.reset()
            if self.is_boat and nav is not None and self.loiter.enter(self.p, nav, self.attitude):
                self.guided.submode = "loiter"
            return True
        if mode == Mode.RTL:
            if self.home_ne is None or nav is None:
                return False
            self.wp.init(self.p)
            self.wp.set_destination(self.home_ne, origin=(nav.north_m, nav.east_m))
            self.guided.reset()
            self.guided.submode = "wp"
            return True
        return True

    def prearm_failures(self) -> list[str]:
        """Failing pre-arm checks (AP_Arming_Rover::pre_arm_checks), empty when arming may proceed."""
        failures = []
        if self.mode == Mode.INITIALISING:
            return ["System not initialised"]
        if self.p.arming_check == 0:
            return []
        if self.p.wp_speed_mps <= 0.0:
            failures.append("WP_SPEED too low")
        if self.mode in _NOT_ARMABLE:
            failures.append("Mode not armable")
        if (self.mode in _NEEDS_POSITION or self.mode in _NEEDS_VELOCITY) and not self.position_ok:
            failures.append("Need Position Estimate")
        return failures

    def arm(self, force: bool = False) -> bool:
        """Arm; ``force`` is the 2989/21196 magic (checks skipped). Idempotent."""
        if self.armed:
            return True
        if self.tracker:
            self.text(SEVERITY_CRITICAL, "Arm: barge tracker has no motors")
            return False
        if not force:
            failures = self.prearm_failures()
            for failure in failures:
                self.text(SEVERITY_CRITICAL, f"PreArm: {failure}")
            if failures:
                return False
        self.armed = True
        self.text(SEVERITY_INFO, "Throttle armed")
        return True

    def disarm(self, force: bool = False) -> bool:
        """Disarm (Rover has no failing disarm check over MAVLink). Idempotent."""
        del force
        if not self.armed:
            return True
        self.armed = False
        self.text(SEVERITY_INFO, "Throttle disarmed")
        return True

    # -------------------------------------------------------------- HEARTBEAT
    @property
    def base_mode(self) -> int:
        """GCS_MAVLINK_Rover::base_mode (STICK_MIXING 0)."""
        bits = 1
        if self.mode in _MANUAL_INPUT:
            bits |= 64
        if self.mode in _AUTOPILOT:
            bits |= 8
        if self.armed and self.mode != Mode.INITIALISING:
            bits |= 128
        return bits

    @property
    def system_status(self) -> int:
        """MAV_STATE: CALIBRATING in INITIALISING, STANDBY in HOLD, ACTIVE otherwise (no failsafes here)."""
        if self.mode == Mode.INITIALISING:
            return 2
        return 3 if self.mode == Mode.HOLD else 4

    @property
    def prearm_ok(self) -> bool:
        return self.armed or not self.prearm_failures()

    # ------------------------------------------------------------ guided inputs
    def in_guided(self) -> bool:
        return self.mode == Mode.GUIDED

    def guided_heading_and_speed(self, heading_rad: float, speed_mps: float) -> None:
        """ModeGuided::set_desired_heading_and_speed (NED heading)."""
        self.guided.set_heading_and_speed(self.t, heading_rad, speed_mps)

    def guided_turn_rate_and_speed(self, rate_rad_s: float, speed_mps: float) -> None:
        """ModeGuided::set_desired_turn_rate_and_speed (clockwise positive)."""
        self.guided.set_turn_rate_and_speed(self.t, rate_rad_s, speed_mps)

    def guided_location(self, north_m: float, east_m: float) -> bool:
        """ModeGuided::set_desired_location: drive there, then (boat) loiter."""
        here = (self.nav.north_m, self.nav.east_m) if self.nav is not None else None
        self.wp.set_destination((north_m, east_m), origin=here)
        self.guided.submode = "wp"
        return True

    def set_desired_speed(self, speed_mps: float) -> bool:
        """MAV_CMD_DO_CHANGE_SPEED: only a waypoint leg has a settable speed (as in ModeGuided/ModeRTL)."""
        if self.mode in (Mode.GUIDED, Mode.RTL) and self.guided.submode == "wp":
            return self.wp.set_speed_max(speed_mps)
        return False

    def desired_location(self) -> tuple[float, float] | None:
        """Mode::get_desired_location (POSITION_TARGET_GLOBAL_INT is only sent when this exists)."""
        if self.mode == Mode.LOITER or (self.mode in (Mode.GUIDED, Mode.RTL) and self.guided.submode == "loiter"):
            return self.loiter.destination
        if self.mode in (Mode.GUIDED, Mode.RTL) and self.guided.submode == "wp":
            return self.wp.destination
        return None

    def nav_output(self) -> tuple[float, float, float]:
        """(nav_bearing deg, target_bearing deg, wp_dist m) for NAV_CONTROLLER_OUTPUT."""
        if self.mode == Mode.LOITER or self.guided.submode == "loiter":
            return self.loiter.report()
        if self.guided.submode == "wp":
            return self.wp.report()
        if self.guided.submode == "heading_speed" and self.guided.have_attitude_target:
            return math.degrees(self.guided.desired_yaw_rad), 0.0, 0.0
        return 0.0, 0.0, 0.0

    # ------------------------------------------------------------------- loop
    def step(self, t: float, dt: float) -> tuple[float, float]:
        """One Rover loop at sim time ``t``: boot, EKF/home, mode update, cascade, mixer.

        Returns:
            (left, right) motor commands in [-1, 1].
        """
        self.t = t
        if self.t_boot is None:
            self.t_boot = t
        if self.mode == _INITIALISING and t - self.t_boot >= self.boot_s:
            if self.tracker or not self.set_mode(self.p.initial_mode):  # unusable INITIAL_MODE: HOLD
                self.set_mode(Mode.HOLD)
        if not self.armed or self.ekf_origin_ne is None:  # armed with an origin: nothing to update (usual)
            self._update_origin_and_home(t)
        p = self.params.autopilot_params()
        nav = self.nav
        if nav is None or self.mode == _INITIALISING:
            return self.motors.output(p, False, dt)
        self._update_mode(p, nav, t, dt)
        return self.motors.output(p, self.armed, dt)

    def _update_origin_and_home(self, t: float) -> None:
        nav = self.nav
        if nav is None or not nav.fix or self.mode == _INITIALISING:
            return
        if self.armed and self.ekf_origin_ne is not None:  # the usual case: nothing to update
            return
        here = (nav.north_m, nav.east_m)
        if self.ekf_origin_ne is None:
            self.ekf_origin_ne = here
            self.text(SEVERITY_INFO, "EKF3 IMU0 origin set")
            self.text(SEVERITY_INFO, "EKF3 IMU0 is using GPS")
            self.events.append("origin")
        if self.armed or t - self._home_checked_t < _HOME_UPDATE_PERIOD_S:
            return
        self._home_checked_t = t
        if self.home_ne is not None and math.dist(here, self.home_ne) < _HOME_MINCHANGE_M:
            return
        self.home_ne = here
        self.events.append("home")

    def _update_mode(self, p: AutopilotParams, nav: NavState, t: float, dt: float) -> None:
        motors = self.motors
        mode = self.mode
        if mode in _GUIDED_OR_RTL:
            self.guided.update(self, p, nav, t, dt)
        elif mode in _HOLD_OR_MANUAL:
            # HOLD: "stop motors and center steering"; MANUAL with centred sticks outputs the same.
            motors.set_throttle(p, self.armed, 0.0)
            motors.set_steering(0.0)
        elif mode in _ACRO_OR_STEERING:
            self._stop_vehicle(p, nav, t, dt)
        elif mode == _LOITER:
            self.loiter.update(self, p, nav, t, dt)

    # Helpers the navigation code calls (Mode::calc_steering_to_heading, calc_throttle, stop_vehicle).
    def calc_steering_to_heading(self, p: AutopilotParams, nav: NavState, t: float, dt: float, heading: float) -> None:
        out = self.attitude.steering_out_heading(p, t, dt, heading, nav.yaw_rad, nav.yaw_rate_rad_s, nav.vel_n_mps,
                                                 nav.vel_e_mps, self.motors.limits)
        # max(-4500, min(4500, out * 4500)) written out (same result, NaN included): this runs at 50 Hz per tug
        cd = out * 4500.0
        cd = cd if cd < 4500.0 else 4500.0
        self.motors.steering_cd = cd if cd > -4500.0 else -4500.0  # set_steering

    def calc_steering_from_turn_rate(self, p: AutopilotParams, nav: NavState, t: float, dt: float, rate: float) -> None:
        out = self.attitude.steering_out_rate(p, t, dt, rate, nav.yaw_rad, nav.yaw_rate_rad_s, nav.vel_n_mps,
                                              nav.vel_e_mps, self.motors.limits)
        self.motors.set_steering(_steering_cd(out))

    def calc_throttle(self, p: AutopilotParams, nav: NavState, t: float, dt: float, target_speed: float) -> None:
        att = self.attitude
        target_speed = att.desired_speed_accel_limited(p, t, target_speed, dt)
        if target_speed == 0.0:
            out, _stopped = att.throttle_out_stop(p, t, dt, nav.yaw_rad, nav.vel_n_mps, nav.vel_e_mps,
                                                  self.motors.limits)
        else:
            out = att.throttle_out_speed(p, t, dt, target_speed, nav.yaw_rad, nav.vel_n_mps, nav.vel_e_mps,
                                         self.motors.limits)
        self.motors.set_throttle(p, self.armed, 100.0 * out)

    def _stop_vehicle(self, p: AutopilotParams, nav: NavState, t: float, dt: float) -> None:
        out, _stopped = self.attitude.throttle_out_stop(p, t, dt, nav.yaw_rad, nav.vel_n_mps, nav.vel_e_mps,
                                                        self.motors.limits)
        self.motors.set_throttle(p, self.armed, 100.0 * out)
        self.motors.set_steering(0.0)

    stop_vehicle = _stop_vehicle


def _steering_cd(out: float) -> float:
    """``max(-4500, min(4500, out * 4500))`` without the builtin calls (same result, NaN included)."""
    cd = out * 4500.0
    cd = cd if cd < 4500.0 else 4500.0
    return cd if cd > -4500.0 else -4500.0
