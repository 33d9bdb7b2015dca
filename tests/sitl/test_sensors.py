"""GPS and compass models: noise statistics, bias random walk, rate, latency, wrapping, seeding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.sensors import BARGE, CompassBank, CompassParams, CompassReading, GpsBank, GpsParams, GpsReading


def run_gps(params, n, seconds, dt=0.01, seed=0, pos=None, vel=None):
    bank = GpsBank(params, n, np.random.default_rng(seed))
    pos = np.zeros((n, 2)) if pos is None else pos
    vel = np.zeros((n, 2)) if vel is None else vel
    out = []
    for k in range(1, round(seconds / dt) + 1):
        t = k * dt
        if bank.due(t):
            bank.sample(t, pos, vel)
        out += bank.pop_available(t)
    return bank, out


def test_gps_white_noise_has_the_configured_sigma_and_no_mean():
    p = GpsParams(noise_sigma_m=0.05, bias_walk_m_per_sqrt_s=0.0, velocity_sigma_mps=0.03, latency_s=0.0)
    _, out = run_gps(p, 400, 2.0, dt=0.05)
    z = np.array([(r.x_m, r.y_m) for r in out])
    zv = np.array([(r.vx_mps, r.vy_mps) for r in out])
    assert len(z) == 400 * 10
    assert np.abs(z.mean(axis=0)).max() < 4 * 0.05 / math.sqrt(len(z))
    np.testing.assert_allclose(z.std(axis=0), 0.05, rtol=0.05)
    np.testing.assert_allclose(zv.std(axis=0), 0.03, rtol=0.05)
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 0.05
    assert all(r.h_acc_m == 0.05 for r in out)


def test_gps_bias_is_a_random_walk():
    p = GpsParams(rate_hz=5.0, noise_sigma_m=0.0, bias_walk_m_per_sqrt_s=0.01, velocity_sigma_mps=0.0, latency_s=0.0)
    bank, out = run_gps(p, 1500, 5.0, dt=0.1)
    n_fixes = 25
    # after k fixes, each axis has variance k * sigma_b^2 * period
    expect = math.sqrt(n_fixes * 0.01**2 / 5.0)
    np.testing.assert_allclose(bank.bias.std(axis=0), expect, rtol=0.06)
    last = {r.source: (r.x_m, r.y_m) for r in out}  # with no white noise a fix is exactly the bias
    np.testing.assert_allclose([last[i] for i in range(1500)], bank.bias, atol=1e-15)


def test_gps_rate_phase_and_latency():
    p = GpsParams(rate_hz=10.0, latency_s=0.25)
    pos = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    bank, out = run_gps(p, 3, 10.0, pos=pos)
    for i in range(3):
        times = np.array([r.t_s for r in out if r.source == i])
        np.testing.assert_allclose(np.diff(times), 0.1, atol=1e-9)  # on its grid
        assert abs(len(times) - (10.0 - 0.25) * 10) <= 1
    assert len({round(r.t_s % 0.1, 3) for r in out}) > 1  # the receivers are not in phase
    for r in out:
        assert r.available_t_s == pytest.approx(r.t_s + 0.25)
    assert len(bank.queue) >= 2  # the last quarter second is still in flight
    assert np.hypot(np.mean([r.x_m for r in out if r.source == 2]) - 5.0,
                    np.mean([r.y_m for r in out if r.source == 2]) - 6.0) < 0.05


def test_compass_noise_wraps_and_gyro():
    p = CompassParams(rate_hz=10.0, noise_sigma_rad=0.05, gyro_sigma_rps=0.01)
    n = 300
    bank = CompassBank(p, n, np.random.default_rng(2), sources=np.full(n, BARGE))
    yaw = np.full(n, math.pi - 0.01)  # near the wrap: noisy readings fall on both sides of +-pi
    out = []
    for k in range(1, 101):
        t = k * 0.01
        if bank.due(t):
            bank.sample(t, yaw, np.full(n, 0.2))
        out += bank.pop_available(t)
    z = np.array([r.yaw_rad for r in out])
    assert np.all((z > -math.pi) & (z <= math.pi)) and (z < 0).any()
    err = np.angle(np.exp(1j * (z - yaw[0])))
    assert abs(err.mean()) < 0.01 and err.std() == pytest.approx(0.05, rel=0.06)
    rates = np.array([r.yaw_rate_rps for r in out])
    assert rates.std() == pytest.approx(0.01, rel=0.06) and abs(rates.mean() - 0.2) < 0.002
    assert all(isinstance(r, CompassReading) and r.source == BARGE for r in out)


def test_banks_are_reproducible_from_their_generator():
    a = run_gps(GpsParams(), 5, 3.0, seed=11)[1]
    b = run_gps(GpsParams(), 5, 3.0, seed=11)[1]
    c = run_gps(GpsParams(), 5, 3.0, seed=12)[1]
    assert a == b and a != c and all(isinstance(r, GpsReading) for r in a)


def test_params_validation_names_the_field():
    with pytest.raises(ValueError, match="rate_hz"):
        GpsParams(rate_hz=100.0)
    with pytest.raises(ValueError, match="noise_sigma_m"):
        GpsParams(noise_sigma_m=-1.0)
    with pytest.raises(ValueError, match="latency_s"):
        CompassParams(latency_s=5.0)
