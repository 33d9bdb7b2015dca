"""The neighbours' closed-form update (`Track.update_full_cv`) is `Track.update` with ``H = I``, and filterpy's.

Same inputs through both paths: the prediction from the track's time, the gate, the verdicts, the
reject counting and the restart must agree, and the numbers to round-off (relative 1e-10).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from tugswarm.core.estimator import NeighbourTrack
from tugswarm.core.kalman import CV_MODEL, OWN_MODEL, EstimatorParams, Track, Verdict

PARAMS = EstimatorParams()
H = np.eye(4)


def _spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T + 0.1 * np.eye(n))


def _R(r_pos: tuple[float, float, float], r_vel: float) -> np.ndarray:
    xx, xy, yy = r_pos
    return np.array([[xx, xy, 0, 0], [xy, yy, 0, 0], [0, 0, r_vel, 0], [0, 0, 0, r_vel]], dtype=float)


def _pair(rng: np.random.Generator, scale: float) -> tuple[Track, Track]:
    x0, P0 = rng.normal(size=4), _spd(rng, 4, scale)
    return Track(CV_MODEL, x0, P0, 1.0, PARAMS), Track(CV_MODEL, x0, P0, 1.0, PARAMS)


@settings(derandomize=True, max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([1e-4, 1e-2, 1.0, 1e2]), st.sampled_from([0.0, 0.05, 0.1, 2.0]),
       st.sampled_from([0.0, 0.5, 3.0]))
def test_full_cv_update_equals_track_update_and_filterpy(seed: int, scale: float, dt: float, spread: float) -> None:
    rng = np.random.default_rng(seed)
    fast, ref = _pair(rng, scale)
    L = rng.normal(size=(2, 2)) * math.sqrt(scale)
    cov = L @ L.T + 1e-3 * scale * np.eye(2)
    r_pos, r_vel = (float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 1])), float(rng.uniform(0.1, 2.0) * scale)
    R = _R(r_pos, r_vel)
    x_pred, P_pred = ref.predicted(1.0 + dt)
    z = x_pred + rng.normal(size=4) * math.sqrt(scale) * spread  # spread 3: often beyond the gate
    v_ref = ref.update(1.0 + dt, z.copy(), H, R, source="state")
    v_fast = fast.update_full_cv(1.0 + dt, z.tolist(), r_pos, r_vel, source="state")
    assert v_fast is v_ref
    assert fast.last_d2 == pytest.approx(ref.last_d2, rel=1e-9)
    assert fast.t == ref.t and fast.rejects == ref.rejects
    np.testing.assert_allclose(fast.x, ref.x, rtol=1e-10, atol=1e-12 * math.sqrt(scale))
    np.testing.assert_allclose(fast.P, ref.P, rtol=1e-9, atol=1e-12 * scale)
    assert np.array_equal(fast.P, fast.P.T)  # mirrored: exactly symmetric
    if v_ref is Verdict.ACCEPTED:  # and filterpy's own update from the same prediction
        ekf = ExtendedKalmanFilter(dim_x=4, dim_z=4)
        ekf.x, ekf.P = x_pred.copy(), P_pred.copy()
        ekf.update(z, HJacobian=lambda _s: H, Hx=lambda s: H @ s, R=R)
        np.testing.assert_allclose(fast.x, ekf.x, rtol=1e-10, atol=1e-12 * math.sqrt(scale))
        np.testing.assert_allclose(fast.P, 0.5 * (ekf.P + ekf.P.T), rtol=1e-9, atol=1e-12 * scale)


def test_the_same_sequence_of_verdicts_through_gates_resets_and_reorders() -> None:
    rng = np.random.default_rng(3)
    r_pos, r_vel = (1e-3, 0.0, 1e-3), 0.01
    R = _R(r_pos, r_vel)
    fast, ref = Track(CV_MODEL, np.zeros(4), np.eye(4) * 1e-3, 0.0, PARAMS), Track(CV_MODEL, np.zeros(4), np.eye(4) * 1e-3, 0.0, PARAMS)
    t, verdicts = 0.0, []
    for k in range(60):
        t += 0.1
        z = np.array([0.01 * k, 0.0, 0.1, 0.0]) + rng.normal(size=4) * 0.01
        if 20 <= k < 35:
            z[0] += 50.0  # a jump that persists: gated, then the track restarts on it
        when = t - 0.3 if k == 55 else t  # one out-of-order message (older than the track)
        init = (lambda zz=z: (zz.copy(), R.copy()))
        a = ref.update(when, z.copy(), H, R, reinit=init, source="state")
        b = fast.update_full_cv(when, z.tolist(), r_pos, r_vel, reinit=init, source="state")
        assert a is b, k
        verdicts.append(a)
        np.testing.assert_allclose(fast.x, ref.x, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(fast.P, ref.P, rtol=1e-8, atol=1e-15)
    assert {Verdict.ACCEPTED, Verdict.GATED, Verdict.RESET, Verdict.OUT_OF_ORDER} <= set(verdicts)


def test_a_corrupted_track_restarts_and_a_singular_innovation_raises_as_filterpy() -> None:
    track = Track(CV_MODEL, np.zeros(4), np.eye(4), 0.0, PARAMS)
    track.ekf.x[0] = math.nan
    z = [1.0, 2.0, 0.0, 0.0]
    assert track.update_full_cv(0.1, z, (0.01, 0.0, 0.01), 0.01, reinit=lambda: (np.array(z), np.eye(4))) is Verdict.RESET
    np.testing.assert_array_equal(track.x, z)
    singular = Track(CV_MODEL, np.zeros(4), np.zeros((4, 4)), 0.0, PARAMS)
    with pytest.raises(np.linalg.LinAlgError):  # what scipy.linalg.inv (filterpy's update) raises
        singular.update_full_cv(0.0, z, (0.0, 0.0, 0.0), 0.0)
    with pytest.raises(ValueError, match="cv"):
        Track(OWN_MODEL, np.zeros(6), np.eye(6), 0.0, PARAMS).update_full_cv(0.1, z, (0.01, 0.0, 0.01), 0.01)


def test_neighbour_track_uses_it_with_its_noise_model() -> None:
    a = NeighbourTrack(PARAMS, 0.0, (1.0, 2.0), (0.1, 0.0), ((1e-3, 2e-4), (2e-4, 2e-3)))
    b = Track(CV_MODEL, a.track.x.copy(), a.track.P.copy(), 0.0, PARAMS)
    for k in range(1, 30):
        pos, vel, cov = (1.0 + 0.01 * k, 2.0 - 0.005 * k), (0.1, -0.05), ((1e-3, 2e-4), (2e-4, 2e-3))
        floor = PARAMS.min_pos_std_m**2
        R = _R((1e-3 + floor, 2e-4, 2e-3 + floor), PARAMS.neighbour_vel_std_mps**2)
        assert a.update(0.1 * k, pos, vel, cov) is b.update(0.1 * k, np.array([*pos, *vel]), H, R, source="state")
        np.testing.assert_allclose(a.track.x, b.x, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(a.track.P, b.P, rtol=1e-9, atol=1e-16)
