"""ArduPilot Rover's low-level control, transcribed: AC_PID, AR_AttitudeControl and the skid-steer mixer.

The chain a Rover boat runs every loop (``Mode::calc_steering_to_heading`` and ``Mode::calc_throttle``
into ``AP_MotorsUGV::output``):

1. heading -> turn rate: ``ATC_STR_ANG_P * wrap_pi(heading error)``, clipped by ATC_STR_RAT_MAX and by
   ``sqrt(2 |error| ATC_STR_ACC_MAX)`` so the turn can stop on the heading;
2. turn rate -> steering: slewed by ATC_STR_ACC_MAX, clipped by ATC_STR_RAT_MAX and by the lateral-g
   limit ``ATC_TURN_MAX_G * g / max(|v|, 1 m/s)`` (never below 1 deg/s), then a PID on yaw rate plus
   feed-forward;
3. speed -> throttle: the desired speed is slewed by ATC_ACCEL_MAX/ATC_DECEL_MAX, the base throttle is
   ``v_d * CRUISE_THROTTLE / CRUISE_SPEED`` plus a speed PID; a stop below ATC_STOP_SPEED cuts the output;
4. motors: throttle slew MOT_SLEWRATE, then the skid-steer mixer (asymmetric limits from MOT_THST_ASYM,
   steering range around the best-steering throttle, MOT_STR_THR_MIX priority on saturation,
   left = thr + steer, right = thr - steer, reverse outputs multiplied by the asymmetry), then
   MOT_THR_MIN / MOT_THST_EXPO scaling per motor.

Sources: ``libraries/APM_Control/AR_AttitudeControl.cpp``, ``libraries/AC_PID/AC_PID.cpp``,
``libraries/AR_Motors/AP_MotorsUGV.cpp`` (upstream master as stored). ``millis()`` timeouts become
comparisons of the sim time ``t`` passed in. Angles follow ArduPilot: NED yaw (clockwise from north),
positive turn rate and positive steering = clockwise (to starboard).

Pure: math only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from sitl.params import AutopilotParams

__all__ = [
    "GRAVITY_MSS",
    "Pid",
    "AttitudeControl",
    "Motors",
    "MotorLimits",
    "wrap_pi",
    "constrain",
]

GRAVITY_MSS = 9.80665
_TIMEOUT_S = 0.2  # AR_ATTCONTROL_TIMEOUT_MS
_STEER_SPEED_MIN_MPS = 1.0  # AR_ATTCONTROL_STEER_SPEED_MIN
_STOPPED_HOLD_S = 0.3  # "if we were stopped in the last 300ms, assume we are still stopped"
_ONE_DEG = math.pi / 180.0
_TWO_PI = 2.0 * math.pi

# This loop runs 50 times a second per tug, so the hot methods below inline their small helpers
# (constrain, _alpha, forward_speed, and AR_AttitudeControl's speed_control_active) with the same arithmetic: a Python call costs
# more than the expression it wraps.


def wrap_pi(angle: float) -> float:
    """Wrap to [-pi, pi)."""
    return (angle + math.pi) % _TWO_PI - math.pi


def constrain(value: float, lo: float, hi: float) -> float:
    return lo if value < lo else hi if value > hi else value


def _alpha(dt: float, hz: float) -> float:
    """First-order low-pass coefficient (AP's calc_lowpass_alpha_dt); 0 Hz = no filtering."""
    if hz <= 0.0 or dt <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * hz)
    return dt / (dt + rc)


@dataclass(slots=True)
class Pid:
    """AC_PID's update_all / update_i / get_ff (no slew limiter, notch or PD max: all off by default)."""

    target: float = 0.0
    error: float = 0.0
    derivative: float = 0.0
    integrator: float = 0.0
    reset_filter_pending: bool = True

    def reset_filter(self) -> None:
        self.reset_filter_pending = True

    def reset_i(self) -> None:
        self.integrator = 0.0

    def update_all(self, target: float, measurement: float, dt: float, limit: bool, kp: float, ki: float,
                   kd: float, kimax: float, flt_t: float, flt_e: float, flt_d: float) -> float:
        """P + I + D output (the feed-forward is added by the caller via :meth:`ff`)."""
        if self.reset_filter_pending:
            self.reset_filter_pending = False
            self.target = target
            self.error = target - measurement
            self.derivative = 0.0
        else:
            error_last = self.error
            # _alpha(dt, hz) inlined: 1 when unfiltered, else dt / (dt + 1 / (2 pi hz))
            if flt_t <= 0.0:
                self.target = target
            else:
                self.target += (dt / (dt + 1.0 / (_TWO_PI * flt_t)) if dt > 0.0 else 1.0) * (target - self.target)
            alpha_e = dt / (dt + 1.0 / (_TWO_PI * flt_e)) if flt_e > 0.0 and dt > 0.0 else 1.0
            self.error += alpha_e * ((self.target - measurement) - self.error)
            if dt > 0.0 and kd != 0.0:  # the derivative only matters with a D gain (Rover's default is 0)
                self.derivative += _alpha(dt, flt_d) * ((self.error - error_last) / dt - self.derivative)
        if ki != 0.0 and dt > 0.0:
            # the integrator may only shrink while the output is saturated
            if not limit or (self.integrator > 0.0 > self.error) or (self.integrator < 0.0 < self.error):
                i = self.integrator + self.error * ki * dt
                self.integrator = -kimax if i < -kimax else kimax if i > kimax else i
        else:
            self.integrator = 0.0
        return self.error * kp + self.integrator + self.derivative * kd


class MotorLimits(NamedTuple):
    """AP_MotorsUGV ``limit`` flags of the last output (feed the controllers' anti-windup)."""

    steer_left: bool = False
    steer_right: bool = False
    throttle_lower: bool = False
    throttle_upper: bool = False


_NO_LIMITS = MotorLimits()
_ALL_LIMITS = MotorLimits(True, True, True, True)  # disarmed: every limit set


class AttitudeControl:
    """AR_AttitudeControl: steering from heading or turn rate, throttle from speed, controlled stops.

    Every method takes the navigation state it needs: ``yaw`` (NED, rad), ``yaw_rate`` (rad/s,
    clockwise positive) and the ground velocity ``vel_n``, ``vel_e`` (m/s).
    """

    def __init__(self) -> None:
        self.steer_pid = Pid()
        self.speed_pid = Pid()
        self._steer_turn_last_t: float | None = None
        self.desired_turn_rate = 0.0
        self._speed_last_t: float | None = None
        self.desired_speed = 0.0
        self._stop_last_t: float | None = None
        self._throttle_limit_low = False
        self._throttle_limit_high = False

    @staticmethod
    def forward_speed(yaw: float, vel_n: float, vel_e: float) -> float:
        """Ground velocity along the bow (negative when going astern)."""
        return vel_n * math.cos(yaw) + vel_e * math.sin(yaw)

    @staticmethod
    def turn_rate_from_lat_accel(lat_accel: float, speed: float) -> float:
        if abs(speed) < _STEER_SPEED_MIN_MPS:
            speed = -_STEER_SPEED_MIN_MPS if speed < 0.0 else _STEER_SPEED_MIN_MPS
        return lat_accel / speed

    def turn_rate_from_heading(self, p: AutopilotParams, heading: float, yaw: float, rate_max: float = 0.0) -> float:
        """Desired turn rate [rad/s] toward ``heading`` (both NED rad)."""
        yaw_error = wrap_pi(heading - yaw)
        rate = p.str_ang_p * yaw_error
        if rate_max > 0.0:
            rate = constrain(rate, -rate_max, rate_max)
        if p.str_acc_max_rad_s2 > 0.0:
            stop_limit = math.sqrt(2.0 * abs(yaw_error) * p.str_acc_max_rad_s2)
            rate = constrain(rate, -stop_limit, stop_limit)
        return rate

    def steering_out_heading(self, p: AutopilotParams, t: float, dt: float, heading: float, yaw: float,
                             yaw_rate: float, vel_n: float, vel_e: float, limits: MotorLimits) -> float:
        # turn_rate_from_heading(p, heading, yaw) inlined (rate_max = 0)
        yaw_error = (heading - yaw + math.pi) % _TWO_PI - math.pi
        rate = p.str_ang_p * yaw_error
        if p.str_acc_max_rad_s2 > 0.0:
            stop_limit = math.sqrt(2.0 * abs(yaw_error) * p.str_acc_max_rad_s2)
            rate = -stop_limit if rate < -stop_limit else stop_limit if rate > stop_limit else rate
        return self.steering_out_rate(p, t, dt, rate, yaw, yaw_rate, vel_n, vel_e, limits)

    def steering_out_rate(self, p: AutopilotParams, t: float, dt: float, desired_rate: float, yaw: float,
                          yaw_rate: float, vel_n: float, vel_e: float, limits: MotorLimits) -> float:
        """Steering in about [-1, 1] for a desired turn rate [rad/s, clockwise positive]."""
        dt = 0.0 if dt < 0.0 else 1.0 if dt > 1.0 else dt
        if self._steer_turn_last_t is None or t - self._steer_turn_last_t > _TIMEOUT_S:
            self.steer_pid.reset_filter()
            self.steer_pid.reset_i()
            self.desired_turn_rate = yaw_rate
        self._steer_turn_last_t = t
        rate = desired_rate
        if p.str_acc_max_rad_s2 > 0.0:
            change_max = p.str_acc_max_rad_s2 * dt
            lo, hi = self.desired_turn_rate - change_max, self.desired_turn_rate + change_max
            rate = lo if rate < lo else hi if rate > hi else rate
        limit = p.str_rat_max_rad_s
        if limit > 0.0:
            rate = -limit if rate < -limit else limit if rate > limit else rate
        speed = abs(vel_n * math.cos(yaw) + vel_e * math.sin(yaw))
        # lateral-g limit: turn rate = a_lat / max(|v|, 1 m/s), never below 1 deg/s
        g_limit = p.turn_max_g * GRAVITY_MSS / (speed if speed > _STEER_SPEED_MIN_MPS else _STEER_SPEED_MIN_MPS)
        g_limit = g_limit if g_limit > _ONE_DEG else _ONE_DEG
        self.desired_turn_rate = rate = -g_limit if rate < -g_limit else g_limit if rate > g_limit else rate
        out = self.steer_pid.update_all(
            self.desired_turn_rate, yaw_rate, dt, limits.steer_left or limits.steer_right, p.str_rat_p,
            p.str_rat_i, p.str_rat_d, p.str_rat_imax, p.str_rat_fltt_hz, p.str_rat_flte_hz, p.str_rat_fltd_hz)
        return out + self.steer_pid.target * p.str_rat_ff  # + AC_PID::get_ff() with STR_RAT_FF

    def desired_speed_accel_limited(self, p: AutopilotParams, t: float, desired_speed: float, dt: float) -> float:
        last = self._speed_last_t  # AR_AttitudeControl::speed_control_active(t), inlined
        if last is None or t - last > _TIMEOUT_S or p.accel_max_mps2 <= 0.0:
            return desired_speed
        dt = 0.0 if dt < 0.0 else 1.0 if dt > 1.0 else dt
        prev = self.desired_speed
        if abs(desired_speed) < abs(prev) and p.decel_max_mps2 > 0.0:
            change_max = p.decel_max_mps2 * dt
        else:
            change_max = p.accel_max_mps2 * dt
        lo, hi = prev - change_max, prev + change_max
        return lo if desired_speed < lo else hi if desired_speed > hi else desired_speed

    def throttle_out_speed(self, p: AutopilotParams, t: float, dt: float, desired_speed: float, yaw: float,
                           vel_n: float, vel_e: float, limits: MotorLimits) -> float:
        """Throttle in about [-1, 1] for a desired forward speed [m/s] (negative = astern)."""
        dt = 0.0 if dt < 0.0 else 1.0 if dt > 1.0 else dt
        speed = vel_n * math.cos(yaw) + vel_e * math.sin(yaw)  # forward_speed
        last = self._speed_last_t
        if last is None or t - last > _TIMEOUT_S:  # not speed_control_active(t)
            self.speed_pid.reset_filter()
            self.speed_pid.reset_i()
            self.desired_speed = speed
        self._speed_last_t = t
        self.desired_speed = self.desired_speed_accel_limited(p, t, desired_speed, dt)
        base = 0.0
        if p.cruise_speed_mps > 0.0 and p.cruise_throttle > 0.0:
            base = self.desired_speed * (p.cruise_throttle / p.cruise_speed_mps)
        limit = (limits.throttle_lower or limits.throttle_upper or self._throttle_limit_low
                 or self._throttle_limit_high)
        out = self.speed_pid.update_all(
            self.desired_speed, speed, dt, limit, p.speed_p, p.speed_i, p.speed_d, p.speed_imax, p.speed_fltt_hz,
            p.speed_flte_hz, p.speed_fltd_hz)
        out += self.speed_pid.target * p.speed_ff + base  # ff(SPEED_FF)
        self._throttle_limit_low = self._throttle_limit_high = False
        if not p.brake:
            if self.desired_speed >= 0.0 and out <= 0.0:
                out, self._throttle_limit_low = 0.0, True
            elif self.desired_speed <= 0.0 and out >= 0.0:
                out, self._throttle_limit_high = 0.0, True
        return out

    def throttle_out_stop(self, p: AutopilotParams, t: float, dt: float, yaw: float, vel_n: float, vel_e: float,
                          limits: MotorLimits) -> tuple[float, bool]:
        """Throttle for a controlled stop and whether the boat counts as stopped."""
        stopped = self._stop_last_t is not None and t - self._stop_last_t < _STOPPED_HOLD_S
        limited = self.desired_speed_accel_limited(p, t, 0.0, dt)
        speed = self.forward_speed(yaw, vel_n, vel_e)
        if limited == 0.0 and abs(speed) <= abs(p.stop_speed_mps):
            stopped = True
        if stopped:
            self._stop_last_t = t
            self._speed_last_t = t
            self.speed_pid.reset_filter()
            self.speed_pid.reset_i()
            self.desired_speed = 0.0
            return 0.0, True
        self._stop_last_t = None
        return self.throttle_out_speed(p, t, dt, limited, yaw, vel_n, vel_e, limits), False

    @staticmethod
    def stopping_distance(p: AutopilotParams, speed: float) -> float:
        """Linear-deceleration stopping distance at ATC_ACCEL_MAX [m]."""
        if p.accel_max_mps2 <= 0.0 or speed == 0.0:
            return 0.0
        return 0.5 * speed * speed / p.accel_max_mps2


class Motors:
    """AP_MotorsUGV for a skid-steering boat: throttle/steering in, left/right motor outputs in [-1, 1] out."""

    def __init__(self) -> None:
        self.throttle_pct = 0.0
        """Requested throttle, -100..100 (only settable while armed, as in AP)."""
        self.steering_cd = 0.0
        """Requested steering, -4500..4500 (positive = clockwise)."""
        self._throttle_prev_pct = 0.0
        self.limits = MotorLimits()
        self.left = 0.0
        self.right = 0.0
        self._mixer_p: AutopilotParams | None = None
        self._mixer = (1.0, -1.0, 0.0)

    def set_throttle(self, p: AutopilotParams, armed: bool, throttle_pct: float) -> None:
        if not armed:
            return
        cap = p.thr_max * 100.0
        self.throttle_pct = -cap if throttle_pct < -cap else cap if throttle_pct > cap else throttle_pct

    def set_steering(self, steering_cd: float) -> None:
        self.steering_cd = steering_cd

    def output(self, p: AutopilotParams, armed: bool, dt: float) -> tuple[float, float]:
        """One AP_MotorsUGV::output: slew, skid-steer mixer, scaling; returns (left, right)."""
        if not armed:
            self.throttle_pct = 0.0
        steer_left = steer_right = thr_lower = thr_upper = False
        # slew_limit_throttle: MOT_SLEWRATE is percent of full range per second on the throttle demand
        if p.slew_rate_per_s > 0.0:
            change = p.slew_rate_per_s * 100.0 * dt
            lo, hi = self._throttle_prev_pct - change, self._throttle_prev_pct + change
            demand = self.throttle_pct
            slewed = lo if demand < lo else hi if demand > hi else demand
            thr_upper |= slewed < self.throttle_pct
            thr_lower |= slewed > self.throttle_pct
            self.throttle_pct = slewed
        self._throttle_prev_pct = self.throttle_pct
        if not armed:  # every limit set, outputs zero
            self.limits = _ALL_LIMITS
            self.left = self.right = 0.0
            return 0.0, 0.0
        throttle, steering = self.throttle_pct, self.steering_cd
        cap = p.thr_max * 100.0
        steer_left = steering <= -4500.0
        steer_right = steering >= 4500.0
        thr_lower |= throttle <= -cap
        thr_upper |= throttle >= cap
        steer = (-4500.0 if steering < -4500.0 else 4500.0 if steering > 4500.0 else steering) / 4500.0
        thr = throttle * 0.01
        if p is not self._mixer_p:  # the asymmetry constants change only with the parameter snapshot
            asym = p.thst_asym if p.thst_asym > 1.0 else 1.0
            self._mixer_p, self._mixer = p, (asym, -1.0 / asym, (1.0 + -1.0 / asym) * 0.5)
        asym, lower, best = self._mixer
        steer_range = ((thr if thr > 0.0 else 0.0) - lower) if thr < best else (1.0 - best)
        if steer > steer_range:
            steer, steer_right = steer_range, True
        elif steer < -steer_range:
            steer, steer_left = -steer_range, True
        if thr > 1.0:
            thr, thr_upper = 1.0, True
        elif thr < lower:
            thr, thr_lower = lower, True
        abs_steer = abs(steer)
        sat_ahead, sat_astern = thr + abs_steer, (thr - abs_steer) / lower
        saturation = sat_astern if sat_astern > sat_ahead else sat_ahead  # max() exactly, NaN included
        if saturation > 1.0:
            steer_orig, thr_orig = steer, thr
            mix = constrain(p.str_thr_mix, 0.0, 1.0)
            fair = 1.0 / saturation
            if mix >= 0.5:
                steer *= fair + (1.0 - fair) * (mix - 0.5) / 0.5
                thr = 1.0 - abs(steer) if thr >= best else abs(steer) + lower
            else:
                thr *= fair + (1.0 - fair) * (0.5 - mix) / 0.5
                sign = 1.0 if steer > 0.0 else -1.0
                steer = (1.0 - thr) * sign if thr >= best else (thr - lower) * sign
            if abs(steer) < abs(steer_orig):
                steer_left |= steer_orig < 0.0
                steer_right |= steer_orig > 0.0
            if abs(thr) < abs(thr_orig):
                thr_lower |= thr_orig < 0.0
                thr_upper |= thr_orig > 0.0
        left, right = thr + steer, thr - steer
        if right < 0.0:
            right *= asym
        if left < 0.0:
            left *= asym
        if p.thr_min <= 0.0 and p.thst_expo == 0.0:  # _scaled() with Rover's defaults, inlined
            self.left = 0.0 if left == 0.0 else -1.0 if left < -1.0 else 1.0 if left > 1.0 else left
            self.right = 0.0 if right == 0.0 else -1.0 if right < -1.0 else 1.0 if right > 1.0 else right
        else:
            self.left = self._scaled(p, left)
            self.right = self._scaled(p, right)
        self.limits = (MotorLimits(steer_left, steer_right, thr_lower, thr_upper)
                       if steer_left or steer_right or thr_lower or thr_upper else _NO_LIMITS)
        return self.left, self.right

    @staticmethod
    def _scaled(p: AutopilotParams, out: float) -> float:
        """get_scaled_throttle (MOT_THR_MIN dead band, MOT_THST_EXPO curve) on a [-1, 1] output."""
        if out == 0.0:
            return 0.0
        if p.thr_min <= 0.0 and p.thst_expo == 0.0:  # Rover's defaults: linear, no dead band
            return -1.0 if out < -1.0 else 1.0 if out > 1.0 else out
        pct = out * 100.0
        thr_min = p.thr_min * 100.0
        if thr_min > 0.0:
            pct = (-thr_min if pct < 0.0 else thr_min) + pct * (100.0 - thr_min) * 0.01
        expo = p.thst_expo
        if expo != 0.0 and -1.0 <= expo <= 1.0:
            sign = -1.0 if pct < 0.0 else 1.0
            x = abs(constrain(pct, -100.0, 100.0)) * 0.01
            pct = 100.0 * sign * ((expo - 1.0) + math.sqrt((1.0 - expo) ** 2 + 4.0 * expo * x)) / (2.0 * expo)
        return constrain(pct * 0.01, -1.0, 1.0)
