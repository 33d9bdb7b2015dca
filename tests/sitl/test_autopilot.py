"""The emulated Rover against the real tug dynamics (sitl.dynamics): boot, modes, arming, cascade steps.

The plant is the SITL's own Fossen tug model stepped directly (no world, no sensors), so these tests
isolate the autopilot: truth goes in as the navigation solution.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.autopilot import Autopilot, Mode, NavState
from sitl.dynamics import TugModelParams, propeller_wrench, rk4_tugs, thruster_update
from sitl.params import AutopilotParams, ParamTable

DT = 0.02  # Rover's 50 Hz loop
SUBSTEPS = 2  # physics at 100 Hz


class Plant:
    """One tug of the SITL dynamics, driven by (left, right) commands."""

    def __init__(self, yaw_enu: float = math.pi / 2, current: tuple[float, float] = (0.0, 0.0)) -> None:
        self.p = TugModelParams.froude_scaled_otter(0.5)
        self.s = np.zeros((6, 1))
        self.s[2, 0] = yaw_enu
        self.a = np.zeros((1, 2))
        self.current = np.asarray(current, dtype=float)

    def step(self, left: float, right: float, dt: float) -> None:
        for _ in range(SUBSTEPS):
            self.a = thruster_update(self.a, np.array([[left, right]]), dt / SUBSTEPS, self.p)
            surge, yaw = propeller_wrench(self.a, self.p)
            self.s = rk4_tugs(self.s, np.array([surge, np.zeros(1), yaw]), self.current, dt / SUBSTEPS, self.p)

    def nav(self) -> NavState:
        x, y, psi, u, v, r = self.s[:, 0]
        ve, vn = math.cos(psi) * u - math.sin(psi) * v, math.sin(psi) * u + math.cos(psi) * v
        yaw_ned = (math.pi / 2 - psi + math.pi) % (2 * math.pi) - math.pi
        return NavState(north_m=y, east_m=x, vel_n_mps=vn, vel_e_mps=ve, yaw_rad=yaw_ned, yaw_rate_rad_s=-r)

    @property
    def xy(self) -> np.ndarray:
        return self.s[:2, 0].copy()


class Rig:
    """Autopilot + plant + sim clock."""

    def __init__(self, overrides: tuple[tuple[str, float], ...] = (), **plant) -> None:
        self.plant = Plant(**plant)
        self.ap = Autopilot(ParamTable(AutopilotParams(sysid=3), overrides))
        self.t = 0.0
        self.log: list[tuple[float, NavState, float, float, float]] = []

    def run(self, seconds: float, each=None) -> None:
        for _ in range(round(seconds / DT)):
            if each is not None:
                each(self)
            self.ap.update_nav(self.plant.nav())
            left, right = self.ap.step(self.t, DT)
            self.log.append((self.t, self.plant.nav(), left, right, self.ap.motors.throttle_pct))
            self.plant.step(left, right, DT)
            self.t += DT

    def booted_guided_armed(self) -> Rig:
        self.run(1.5)
        assert self.ap.set_mode(Mode.GUIDED)
        assert self.ap.arm()
        self.log.clear()
        return self

    def texts(self) -> list[str]:
        return [text for _, text in self.ap.statustexts]


def _heading_deg(nav: NavState) -> float:
    return math.degrees(nav.yaw_rad)


# ------------------------------------------------------------------ boot, modes, HEARTBEAT fields
def test_boots_in_initialising_then_hold_and_sets_the_ekf_origin_once() -> None:
    rig = Rig()
    rig.run(0.5)
    assert rig.ap.mode == Mode.INITIALISING
    assert (rig.ap.base_mode, rig.ap.system_status) == (65, 2)  # MANUAL_INPUT | CUSTOM, CALIBRATING
    assert rig.ap.ekf_origin_ne is None
    rig.run(1.0)
    assert rig.ap.mode == Mode.HOLD
    assert (rig.ap.base_mode, rig.ap.system_status) == (1, 3)
    assert rig.ap.ekf_origin_ne == pytest.approx((0.0, 0.0))
    assert rig.texts().count("EKF3 IMU0 origin set") == 1
    assert "origin" in rig.ap.events and "home" in rig.ap.events


@pytest.mark.parametrize(("mode", "disarmed", "armed", "status"), [
    (Mode.HOLD, 1, 129, 3), (Mode.GUIDED, 9, 137, 4), (Mode.MANUAL, 65, 193, 4), (Mode.LOITER, 9, 137, 4),
    (Mode.ACRO, 65, 193, 4),
])
def test_base_mode_and_system_status_are_the_reference_worked_values(mode, disarmed, armed, status) -> None:
    rig = Rig()
    rig.run(1.5)
    assert rig.ap.set_mode(mode)
    assert (rig.ap.base_mode, rig.ap.system_status) == (disarmed, status)
    assert rig.ap.arm()
    assert (rig.ap.base_mode, rig.ap.system_status) == (armed, status)


def test_unknown_and_unemulated_modes_are_refused_with_rovers_text() -> None:
    rig = Rig()
    rig.run(1.5)
    assert not rig.ap.set_mode(2)  # LEARNING is only in pymavlink's legacy map
    assert not rig.ap.set_mode(Mode.AUTO)
    assert not rig.ap.set_mode(Mode.INITIALISING)
    assert rig.texts().count("Flight mode change failed") == 2
    assert rig.ap.mode == Mode.HOLD


def test_arming_checks_report_prearm_failures_and_force_skips_them() -> None:
    rig = Rig()
    rig.run(0.2)
    assert not rig.ap.arm()
    assert "PreArm: System not initialised" in rig.texts()
    rig.run(1.5)
    assert rig.ap.set_mode(Mode.RTL)  # disarmed: every mode change is allowed
    assert not rig.ap.arm()
    assert "PreArm: Mode not armable" in rig.texts()
    assert rig.ap.arm(force=True)
    assert rig.ap.armed and "Throttle armed" in rig.texts()
    assert rig.ap.arm()  # idempotent
    assert rig.ap.disarm() and rig.ap.disarm()
    assert rig.texts().count("Throttle disarmed") == 1


def test_wp_speed_zero_fails_the_parameter_check_unless_arming_check_is_off() -> None:
    rig = Rig(overrides=(("WP_SPEED", 0.0),))
    rig.run(1.5)
    assert not rig.ap.arm()
    assert "PreArm: WP_SPEED too low" in rig.texts()
    rig.ap.params.set("ARMING_CHECK", 0)
    assert rig.ap.arm()


def test_armed_mode_change_needs_a_position_estimate() -> None:
    rig = Rig()
    rig.run(1.5)
    assert rig.ap.arm()
    rig.ap.update_nav(NavState(north_m=0.0, east_m=0.0, fix=False))
    assert not rig.ap.set_mode(Mode.GUIDED)
    assert rig.ap.mode == Mode.HOLD


def test_the_barge_tracker_stays_in_hold_and_never_arms() -> None:
    ap = Autopilot(ParamTable(AutopilotParams(sysid=200)), tracker=True)
    ap.update_nav(NavState(north_m=0.0, east_m=0.0))
    for k in range(100):
        ap.step(k * DT, DT)
    assert ap.mode == Mode.HOLD
    assert not ap.arm(force=True) and not ap.armed
    assert not ap.set_mode(Mode.GUIDED) and ap.mode == Mode.HOLD


# ------------------------------------------------------------------ cascade step responses
def test_heading_step_settles_without_large_overshoot() -> None:
    rig = Rig().booted_guided_armed()  # heading north
    rig.run(15.0, each=lambda r: r.ap.guided_heading_and_speed(math.pi / 2, 0.3))  # east
    headings = [_heading_deg(n) for _, n, *_ in rig.log]
    settled = [t for t, n, *_ in rig.log if abs(_heading_deg(n) - 90.0) > 3.0]
    assert max(headings) - 90.0 < 10.0  # overshoot
    assert settled[-1] - rig.log[0][0] < 6.0  # within 3 deg for good after 6 s
    assert abs(headings[-1] - 90.0) < 1.0
    speed = math.hypot(rig.log[-1][1].vel_n_mps, rig.log[-1][1].vel_e_mps)
    assert speed == pytest.approx(0.3, abs=0.015)


def test_speed_step_tracks_with_the_acceleration_limit() -> None:
    rig = Rig(overrides=(("ATC_ACCEL_MAX", 0.2),)).booted_guided_armed()
    rig.run(10.0, each=lambda r: r.ap.guided_heading_and_speed(0.0, 0.2))
    assert math.hypot(rig.log[-1][1].vel_n_mps, rig.log[-1][1].vel_e_mps) == pytest.approx(0.2, abs=0.01)
    rig.log.clear()
    desired = []
    rig.run(10.0, each=lambda r: (r.ap.guided_heading_and_speed(0.0, 0.45), desired.append(r.ap.attitude.desired_speed)))
    steps = np.diff(desired[1:])
    assert steps.max() <= 0.2 * DT + 1e-9  # the desired speed ramps at ATC_ACCEL_MAX
    final = rig.log[-1][1]
    assert math.hypot(final.vel_n_mps, final.vel_e_mps) == pytest.approx(0.45, abs=0.015)


def test_limits_turn_rate_motor_range_and_throttle_slew_are_honoured() -> None:
    rig = Rig(overrides=(("ATC_STR_RAT_MAX", 20.0), ("MOT_SLEWRATE", 50))).booted_guided_armed()
    demand: list[float] = []
    rig.run(12.0, each=lambda r: (r.ap.guided_heading_and_speed(math.pi, 0.5),  # a 180 deg turn
                                  demand.append(abs(math.degrees(r.ap.attitude.desired_turn_rate)))))
    assert max(demand) == pytest.approx(20.0)  # the demanded turn rate is clipped at ATC_STR_RAT_MAX
    rates = [abs(math.degrees(n.yaw_rate_rad_s)) for _, n, *_ in rig.log]
    # the rate PID follows it with the overshoot its default I gain leaves (the tug turns 40 deg/s unlimited)
    assert 15.0 < max(rates) < 20.0 * 1.4
    outputs = np.array([(left, right) for *_, left, right, _ in rig.log])
    assert np.all(np.abs(outputs) <= 1.0)
    throttle = np.array([thr for *_, thr in rig.log])
    assert np.max(np.abs(np.diff(throttle))) <= 50.0 * DT + 1e-9  # MOT_SLEWRATE percent per second
    assert abs(_heading_deg(rig.log[-1][1])) > 177.0


def test_disarmed_outputs_are_zero_whatever_the_mode_asks() -> None:
    rig = Rig()
    rig.run(1.5)
    rig.ap.set_mode(Mode.GUIDED)
    rig.run(2.0, each=lambda r: r.ap.guided_heading_and_speed(1.0, 0.5))
    assert all(left == 0.0 and right == 0.0 for *_, left, right, _ in rig.log)
    assert np.allclose(rig.plant.xy, 0.0)


def test_hold_stops_the_motors_so_a_boat_drifts_with_the_current() -> None:
    rig = Rig(current=(0.1, 0.0))
    rig.run(1.5)
    rig.ap.arm()
    rig.run(10.0)
    assert rig.ap.mode == Mode.HOLD
    assert all(left == 0.0 and right == 0.0 for *_, left, right, _ in rig.log[80:])
    assert rig.plant.xy[0] > 0.7  # drifted east with the 0.1 m/s current


def test_loiter_holds_position_against_a_current() -> None:
    rig = Rig(current=(0.1, 0.0))
    rig.run(1.5)
    assert rig.ap.set_mode(Mode.LOITER) and rig.ap.arm()
    start = np.array([rig.ap.loiter.destination[1], rig.ap.loiter.destination[0]])  # (east, north)
    rig.run(40.0)
    offsets = [math.hypot(n.east_m - start[0], n.north_m - start[1]) for _, n, *_ in rig.log]
    assert max(offsets[500:]) < rig.ap.p.loit_radius_m + 0.3  # hovers around the loiter circle
    assert rig.ap.desired_location() == rig.ap.loiter.destination


def test_rtl_drives_home_then_loiters() -> None:
    rig = Rig().booted_guided_armed()
    rig.run(8.0, each=lambda r: r.ap.guided_heading_and_speed(math.pi / 2, 0.4))
    assert rig.plant.xy[0] > 2.0
    assert rig.ap.set_mode(Mode.RTL)
    rig.run(25.0)
    assert "Reached destination" in rig.texts()
    assert rig.ap.guided.submode == "loiter"
    assert np.linalg.norm(rig.plant.xy) < rig.ap.p.wp_radius_m + rig.ap.p.loit_radius_m + 0.2
