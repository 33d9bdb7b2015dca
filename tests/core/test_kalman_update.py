"""The track's update is filterpy's `ExtendedKalmanFilter.update`, equation for equation, only cheaper.

kalman.py runs filterpy's Joseph-form update itself (with `small_inverse` instead of scipy's inverse,
and the gate between the innovation and the gain). These tests hold it to filterpy's own method on the
same inputs, for every measurement size the core uses, and to filterpy's exceptions on broken input.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from filterpy.kalman import ExtendedKalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from tugswarm.core.kalman import CV_MODEL, OWN_MODEL, EstimatorParams, Track, Verdict, ekf_update, small_inverse

PARAMS = EstimatorParams()


def _spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T + 0.1 * np.eye(n))


def _filterpy_update(x: np.ndarray, P: np.ndarray, z: np.ndarray, H: np.ndarray, R: np.ndarray) -> ExtendedKalmanFilter:
    ekf = ExtendedKalmanFilter(dim_x=len(x), dim_z=len(z))
    ekf.x, ekf.P = x.copy(), P.copy()
    ekf.update(z, HJacobian=lambda _s: H, Hx=lambda s: H @ s, R=R)
    return ekf


@settings(derandomize=True, max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([(4, 4), (6, 4), (6, 3), (6, 2), (6, 1), (4, 2)]),
       st.sampled_from([1e-4, 1.0, 1e3]))
def test_procedural_update_matches_filterpy_for_every_size(seed: int, dims: tuple[int, int], scale: float) -> None:
    rng = np.random.default_rng(seed)
    n, m = dims
    x, P, R = rng.normal(size=n), _spd(rng, n, scale), _spd(rng, m, scale)
    H, z = rng.normal(size=(m, n)), rng.normal(size=m)
    ref = _filterpy_update(x, P, z, H, R)
    x1, P1 = ekf_update(x, P, z - H @ x, H, R)
    np.testing.assert_allclose(x1, ref.x, rtol=1e-9, atol=1e-12 * scale)
    np.testing.assert_allclose(P1, 0.5 * (ref.P + ref.P.T), rtol=1e-9, atol=1e-12 * scale)


@pytest.mark.parametrize("model, H", [
    (OWN_MODEL, np.eye(4, 6)),                       # own fix: position + velocity
    (OWN_MODEL, np.eye(2, 6)),                       # own fix: position only
    (OWN_MODEL, np.eye(6)[[4, 5]]),                  # heading + yaw rate
    (OWN_MODEL, np.eye(6)[[4]]),                     # heading alone
    (CV_MODEL, np.eye(4)),                           # a neighbour's state
], ids=["fix", "fix-pos", "heading", "yaw", "neighbour"])
def test_track_update_is_filterpy_update_from_the_prediction(model, H: np.ndarray) -> None:  # noqa: ANN001
    rng = np.random.default_rng(11)
    x0 = rng.normal(size=model.dim) * 0.3
    P0 = _spd(rng, model.dim, 0.05)
    m = len(H)
    R, z = _spd(rng, m, 0.01), H @ x0 + rng.normal(size=m) * 0.05
    track = Track(model, x0, P0, 0.0, PARAMS)
    x_pred, P_pred = track.predicted(0.1)
    assert track.update(0.1, z, H, R) is Verdict.ACCEPTED
    ref = _filterpy_update(x_pred, P_pred, z, H, R)
    np.testing.assert_allclose(track.x, ref.x, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(track.P, 0.5 * (ref.P + ref.P.T), rtol=1e-10, atol=1e-13)
    for name in ("y", "S", "SI", "K"):  # the diagnostics filterpy keeps, kept the same way
        np.testing.assert_allclose(getattr(track.ekf, name), getattr(ref, name), rtol=1e-10, atol=1e-13, err_msg=name)
    assert track.last_d2 == pytest.approx(float(ref.y @ ref.SI @ ref.y), rel=1e-10)
    assert track.ekf.mahalanobis == pytest.approx(ref.mahalanobis, rel=1e-9)  # filterpy's lazy diagnostics work


def test_a_gated_measurement_leaves_state_and_gain_alone() -> None:
    track = Track(CV_MODEL, np.zeros(4), np.eye(4) * 0.01, 0.0, PARAMS)
    x, P = track.x.copy(), track.P.copy()
    assert track.update(0.1, np.array([50.0, 0.0, 0.0, 0.0]), np.eye(4), np.eye(4) * 0.01) is Verdict.GATED
    np.testing.assert_array_equal(track.x, x)
    np.testing.assert_array_equal(track.P, P)
    assert track.last_d2 > 1e4 and track.ekf.y[0] == pytest.approx(50.0)  # the refused innovation is still visible


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6])
def test_small_inverse_is_the_inverse(n: int) -> None:
    rng = np.random.default_rng(n)
    for scale in (1e-6, 1.0, 1e6):
        S = _spd(rng, n, scale)
        np.testing.assert_allclose(small_inverse(S) @ S, np.eye(n), atol=1e-9)
        np.testing.assert_allclose(small_inverse(S), scipy.linalg.inv(S), rtol=1e-9)


def test_small_inverse_of_a_matrix_whose_leading_block_is_singular() -> None:
    swap = np.roll(np.eye(4), 2, axis=1)  # regular, but its top-left 2x2 block is zero
    np.testing.assert_allclose(small_inverse(swap), swap.T, atol=1e-15)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_small_inverse_raises_what_filterpy_raised(n: int) -> None:
    bad = np.eye(n)
    bad[0, 0] = math.nan
    with pytest.raises(ValueError):
        small_inverse(bad)
    with pytest.raises(ValueError):
        scipy.linalg.inv(bad)  # what filterpy's update called
    with pytest.raises(np.linalg.LinAlgError):
        small_inverse(np.zeros((n, n)))


@pytest.mark.parametrize("select", [slice(0, 4), slice(0, 2), slice(4, 6), slice(4, 5), slice(0, 3)])
def test_a_selection_update_is_the_update_with_that_H_bit_for_bit(select: slice) -> None:
    # Track.update's `select` (the own fix, heading, barge pose) takes H's products by slicing: the
    # same state, covariance, gain and diagnostics as the matrix products, to the last bit, over a run
    # of predictions and updates (accepted and gated, with an angle among the measured entries).
    rng = np.random.default_rng(7)
    m = select.stop - select.start
    H = np.eye(6)[select]
    x0, P0 = rng.normal(size=6), _spd(rng, 6, 0.5)
    a, b = Track(OWN_MODEL, x0, P0, 0.0, PARAMS), Track(OWN_MODEL, x0, P0, 0.0, PARAMS)
    angles = (4 - select.start,) if select.start <= 4 < select.stop else ()
    verdicts = set()
    for k in range(1, 200):
        z = b.predicted(0.1 * k)[0][select] + rng.normal(scale=0.3 if k % 17 else 30.0, size=m)
        R = _spd(rng, m, 0.05)
        va = a.update(0.1 * k, z, H, R, angles=angles, source="s")
        vb = b.update(0.1 * k, z, H, R, angles=angles, source="s", select=select)
        assert va is vb
        verdicts.add(vb)
        for name in ("x", "P", "y", "S", "SI", "K"):
            assert np.asarray(getattr(a.ekf, name)).tobytes() == np.asarray(getattr(b.ekf, name)).tobytes(), (k, name)
        assert a.last_d2 == b.last_d2 and a.t == b.t
    assert verdicts == {Verdict.ACCEPTED, Verdict.GATED}
