"""The tug model against analytic cases: thrust balance, yaw balance, current drift, energy, scaling."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sitl.dynamics import (
    TugModelParams, coeffs, derived_numbers, mass_matrices, nu_derivative, propeller_wrench, rk4_tugs,
    semi_implicit_tugs, thruster_update, tug_outline,
)
from sitl.environment import EnvironmentParams, wind_wrench

P = TugModelParams()


def simulate(p, command, seconds, *, dt=0.01, current=(0.0, 0.0), integrator=rk4_tugs, s0=None):
    """Drive n tugs with a fixed (n, 2) command; returns the final (6, n) state."""
    command = np.atleast_2d(np.asarray(command, dtype=float))
    n = len(command)
    s = np.zeros((6, n)) if s0 is None else np.array(s0, dtype=float)
    prop = np.zeros((n, 2))
    cur = np.asarray(current, dtype=float)
    for _ in range(round(seconds / dt)):
        prop = thruster_update(prop, command, dt, p)
        tau = np.zeros((3, n))
        tau[0], tau[2] = propeller_wrench(prop, p)
        s = integrator(s, tau, cur, dt, p)
    return s


def quad_root(lin, quad, force):
    return (-lin + math.sqrt(lin * lin + 4.0 * quad * force)) / (2.0 * quad)


def m2c(m, nu):
    """PVS gnc.m2c, 3-DOF branch, written out independently of sitl.dynamics."""
    c = np.zeros((3, 3))
    c[0, 2] = -m[1, 1] * nu[1] - m[1, 2] * nu[2]
    c[1, 2] = m[0, 0] * nu[0]
    c[2, 0], c[2, 1] = -c[0, 2], -c[1, 2]
    return c


def test_derivative_equals_the_matrix_form_of_fossens_model():
    # the monomial implementation against M nu_dot = tau - C_RB(nu) nu - C_A(nu_r) nu_r - D nu_r + M_A nu_c_dot
    rng = np.random.default_rng(7)
    m_rb, m_a = mass_matrices(P)
    psi, nu, tau = rng.uniform(-3, 3, 9), rng.normal(0, 0.6, (3, 9)), rng.normal(0, 1, (3, 9))
    current = np.array([0.2, -0.15])
    got = nu_derivative(psi, nu, tau, current, coeffs(P))
    for k in range(9):
        c, s = math.cos(psi[k]), math.sin(psi[k])
        uc, vc = c * current[0] + s * current[1], -s * current[0] + c * current[1]
        n = nu[:, k]
        nr = n - np.array([uc, vc, 0.0])
        d = np.diag([P.surge_lin_nspm, P.sway_lin_nspm, P.yaw_lin_nms]) + np.diag(
            [P.surge_quad_ns2pm2, P.sway_quad_ns2pm2, P.yaw_quad_nms2]) * np.abs(nr)
        rhs = tau[:, k] - m2c(m_rb, n) @ n - m2c(m_a, nr) @ nr - d @ nr + m_a @ np.array([n[2] * vc, -n[2] * uc, 0])
        np.testing.assert_allclose(got[:, k], np.linalg.solve(m_rb + m_a, rhs), rtol=1e-12, atol=1e-12)


def test_straight_line_terminal_speed_is_the_thrust_balance():
    cmds = np.array([1.0, 0.5, 0.2])  # three tugs in one vectorised run
    s = simulate(P, np.column_stack((cmds, cmds)), 20.0, dt=0.02)
    for k, cmd in enumerate(cmds):
        expected = quad_root(P.surge_lin_nspm, P.surge_quad_ns2pm2, 2.0 * cmd * P.thrust_forward_max_n)
        assert s[3, k] == pytest.approx(expected, rel=1e-7)
    assert np.all(np.abs(s[[1, 4, 5]]) < 1e-12)  # straight: no sway, no yaw, no drift off the line
    assert s[3, 0] == pytest.approx(derived_numbers(P)["terminal_speed_mps"], rel=1e-7)


def test_astern_is_weaker_by_the_otter_ratio():
    s = simulate(P, [[-1.0, -1.0]], 10.0, dt=0.02)
    expected = quad_root(P.surge_lin_nspm, P.surge_quad_ns2pm2, 2.0 * P.thrust_astern_max_n)
    assert s[3, 0] == pytest.approx(-expected, rel=1e-6)
    assert P.thrust_astern_max_n / P.thrust_forward_max_n == pytest.approx(66.7 / 119.7)


def test_pivot_turn_rate_is_the_yaw_damping_balance_exactly_without_cg_offset():
    # equal and opposite thrusts (left astern, right ahead): no surge force, moment 2 l T
    p = dataclasses.replace(P, x_g_m=0.0)
    ahead = P.thrust_astern_max_n / P.thrust_forward_max_n
    s = simulate(p, [[-1.0, ahead]], 6.0, dt=0.02)
    moment = 2.0 * p.prop_lateral_offset_m * p.thrust_astern_max_n
    r = quad_root(p.yaw_lin_nms, p.yaw_quad_nms2, moment)
    assert s[5, 0] == pytest.approx(r, rel=1e-9)
    assert abs(s[3, 0]) < 1e-9 and abs(s[4, 0]) < 1e-9
    assert derived_numbers(p)["pivot_yaw_rate_rps"] == pytest.approx(r)


def test_pivot_turn_with_the_otter_cg_offset_is_close_to_the_balance():
    # the 0.153 m (scaled) CG offset couples yaw into surge (centripetal), second order in r
    ahead = P.thrust_astern_max_n / P.thrust_forward_max_n
    s = simulate(P, [[-1.0, ahead]], 6.0, dt=0.02)
    r = derived_numbers(P)["pivot_yaw_rate_rps"]
    assert s[5, 0] == pytest.approx(r, rel=0.03)
    assert s[5, 0] > 0.0  # more right thrust turns counter-clockwise (to port)


def test_differential_thrust_turns_towards_the_weaker_side():
    cmds = np.array([[0.2, 0.8], [0.8, 0.2], [-0.5, 0.5]])
    s = simulate(P, cmds, 5.0, dt=0.02)
    np.testing.assert_array_equal(np.sign(s[5]), [1.0, -1.0, 1.0])
    s2 = simulate(P, cmds, 5.5, dt=0.02)
    np.testing.assert_allclose(s2[5], s[5], rtol=1e-3)  # steady yaw rate


def test_zero_thrust_drifts_to_the_current_velocity():
    current = (0.2 * math.cos(0.5), 0.2 * math.sin(0.5))
    s0 = np.zeros((6, 3))
    s0[2] = (0.0, 1.0, -2.5)  # three headings; the hull's own dynamics differ per heading
    s0[5] = (0.0, 0.5, -0.3)  # and some starting rotation
    s = simulate(P, np.zeros((3, 2)), 25.0, dt=0.02, current=current, s0=s0)
    w = np.exp(1j * s[2]) * (s[3] + 1j * s[4])
    np.testing.assert_allclose(w.real, current[0], atol=1e-6)
    np.testing.assert_allclose(w.imag, current[1], atol=1e-6)
    assert np.all(np.abs(s[5]) < 1e-6)


def test_without_damping_or_thrust_kinetic_energy_is_conserved():
    # C(nu) is skew-symmetric in the m2c form, so it does no work: a check of the Coriolis terms
    p = dataclasses.replace(P, surge_lin_nspm=0.0, surge_quad_ns2pm2=0.0, sway_lin_nspm=0.0,
                            sway_quad_ns2pm2=0.0, yaw_lin_nms=0.0, yaw_quad_nms2=0.0)
    m = sum(mass_matrices(p))
    s = np.zeros((6, 1))
    s[3:, 0] = (0.6, -0.2, 0.8)
    e0 = 0.5 * s[3:, 0] @ m @ s[3:, 0]
    prop = np.zeros((1, 2))
    for _ in range(250):
        s = rk4_tugs(s, np.zeros((3, 1)), np.zeros(2), 0.02, p)
    e1 = 0.5 * s[3:, 0] @ m @ s[3:, 0]
    assert e1 == pytest.approx(e0, rel=1e-7)
    assert not np.allclose(s[3:, 0], (0.6, -0.2, 0.8))  # and the motion is not trivial
    assert prop.sum() == 0.0


def test_thruster_lag_saturation_and_asymmetry():
    dt = 0.01
    prop = np.zeros((1, 2))
    steps = round(P.thruster_time_constant_s / dt)
    for _ in range(steps):
        prop = thruster_update(prop, np.array([[5.0, -1.0]]), dt, P)  # 5 saturates to 1
    np.testing.assert_allclose(prop[0], [1 - math.exp(-1), -(1 - math.exp(-1))], rtol=1e-9)
    for _ in range(200):
        prop = thruster_update(prop, np.array([[5.0, -1.0]]), dt, P)
    x, n = propeller_wrench(prop, P)
    assert x[0] == pytest.approx(P.thrust_forward_max_n - P.thrust_astern_max_n)
    # left ahead, right astern: clockwise (negative) moment
    assert n[0] == pytest.approx(-P.prop_lateral_offset_m * (P.thrust_forward_max_n + P.thrust_astern_max_n))


def test_froude_scaling_reproduces_the_otter_at_full_size_and_scales_by_the_laws():
    otter = TugModelParams.froude_scaled_otter(2.0)
    m_rb, m_a = mass_matrices(otter)
    m = m_rb + m_a
    assert otter.mass_kg == pytest.approx(80.0)
    assert (m[0, 0], m[1, 1], m[1, 2]) == pytest.approx((85.5, 162.5, 12.25), rel=1e-3)
    assert m[2, 2] == pytest.approx(42.65, rel=2e-3)
    assert otter.thrust_forward_max_n == pytest.approx(119.7)
    assert derived_numbers(otter)["terminal_speed_mps"] == pytest.approx(6 * 0.5144, rel=1e-9)
    small = TugModelParams.froude_scaled_otter(0.5)
    lam = 0.25
    assert small.mass_kg == pytest.approx(otter.mass_kg * lam**3)
    assert small.inertia_z_cg_kgm2 == pytest.approx(otter.inertia_z_cg_kgm2 * lam**5)
    assert small.thruster_time_constant_s == pytest.approx(otter.thruster_time_constant_s * math.sqrt(lam))
    big, sm = derived_numbers(otter), derived_numbers(small)
    assert sm["terminal_speed_mps"] == pytest.approx(big["terminal_speed_mps"] * math.sqrt(lam))
    assert sm["pivot_yaw_rate_rps"] == pytest.approx(big["pivot_yaw_rate_rps"] / math.sqrt(lam))
    assert sm["surge_time_constant_s"] == pytest.approx(big["surge_time_constant_s"] * math.sqrt(lam))


def test_semi_implicit_agrees_with_rk4_on_a_manoeuvre():
    cmd = [[0.3, 0.9]]
    a = simulate(P, cmd, 6.0)
    b = simulate(P, cmd, 6.0, integrator=semi_implicit_tugs)
    np.testing.assert_allclose(b[3:, 0], a[3:, 0], rtol=1e-5)  # the same steady state
    assert np.hypot(*(a[:2, 0] - b[:2, 0])) < 0.05  # within 5 cm after a 6 s turning run (~1 m/s)


def test_parameter_validation_names_the_field():
    with pytest.raises(ValueError, match="mass_kg"):
        TugModelParams(mass_kg=-1.0)
    with pytest.raises(ValueError, match="thruster_time_constant_s"):
        TugModelParams(thruster_time_constant_s=0.0)
    with pytest.raises(ValueError, match="x_g_m"):
        TugModelParams(x_g_m=1.0)
    with pytest.raises(ValueError, match="length_m"):
        TugModelParams.froude_scaled_otter(5.0)
    with pytest.raises(ValueError, match="surge_lin_nspm"):
        TugModelParams(surge_lin_nspm=float("nan"))


def test_outline_bow_first_and_within_the_collision_disc():
    o = tug_outline(P)
    assert tuple(o[0]) == pytest.approx((P.length_m / 2, 0.0))
    assert np.max(np.hypot(o[:, 0], o[:, 1])) <= P.length_m / 2 + 1e-12


def test_wind_pushes_downwind_and_weathervanes():
    wind = np.array([5.0, 0.0])  # blowing towards east
    # bow into the wind (yaw pi): pushed back (+x world = -x body), no side force, no moment
    x, y, n = wind_wrench(wind, np.array([math.pi]), np.zeros(1), np.zeros(1), 0.02, 0.04, 0.5, 0.7, 0.8, 0.1)
    assert x[0] < 0 and abs(y[0]) < 1e-12 and abs(n[0]) < 1e-12
    q = 0.5 * 1.224 * 25.0
    assert -x[0] == pytest.approx(0.7 * q * 0.02)
    # wind from port bow (yaw 3pi/4: the wind comes from 45 deg to port): pushed to starboard, bow to port
    x, y, n = wind_wrench(wind, np.array([3 * math.pi / 4]), np.zeros(1), np.zeros(1), 0.02, 0.04, 0.5, 0.7, 0.8, 0.1)
    assert y[0] < 0 and n[0] > 0
    assert EnvironmentParams(wind_speed_mps=5.0).wind_direction_rad == 0.0
