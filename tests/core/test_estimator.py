"""The tug's estimators: honest covariances, gating, ordering, angle wrapping, latency compensation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from tugswarm.core.estimator import BargeEstimator, EstimatorParams, NeighbourTrack, OwnEstimator, Verdict
from tugswarm.core.kalman import (
    BARGE_MODEL,
    CV_MODEL,
    OWN_MODEL,
    Track,
    ekf_predict,
    chi_square_quantile,
    ekf_update,
    gate_threshold,
    wrap_angle,
)

P = EstimatorParams()


def _psd_symmetric(M: np.ndarray) -> bool:
    return bool(np.allclose(M, M.T, atol=0.0, rtol=0.0) and np.linalg.eigvalsh(M).min() >= -1e-12)


def _own_at(t: float, x: float, y: float, vx: float, vy: float) -> OwnEstimator:
    own = OwnEstimator(P)
    own.update_fix(t, np.array([x, y]), np.array([vx, vy]))
    return own


# --- the procedural forms and filterpy's class agree (filterpy's test_procedure_form idea) ---------


def test_procedural_update_matches_filterpy_class() -> None:
    rng = np.random.default_rng(7)
    A = rng.normal(size=(6, 6))
    P0 = A @ A.T + np.eye(6)
    x0 = rng.normal(size=6)
    H = rng.normal(size=(3, 6))
    R = np.diag([0.3, 0.2, 0.1])
    z = rng.normal(size=3)
    ekf = ExtendedKalmanFilter(dim_x=6, dim_z=3)
    ekf.x, ekf.P = x0.copy(), P0.copy()
    ekf.update(z, HJacobian=lambda _s: H, Hx=lambda s: H @ s, R=R)
    x1, P1 = ekf_update(x0, P0, z - H @ x0, H, R)
    np.testing.assert_allclose(ekf.x, x1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(0.5 * (ekf.P + ekf.P.T), P1, rtol=0, atol=1e-12)


def test_track_update_matches_procedural_predict_then_update() -> None:
    x0, P0 = np.array([0.0, 0.0, 1.0, 0.5]), np.eye(4)
    track = Track(CV_MODEL, x0, P0, 0.0, P)
    H, R, z = np.eye(2, 4), np.eye(2) * 0.04, np.array([1.1, 0.4])
    assert track.update(1.0, z, H, R) is Verdict.ACCEPTED
    xp, Pp = ekf_predict(x0, P0, CV_MODEL.fx(x0, 1.0), CV_MODEL.F(x0, 1.0), CV_MODEL.Q(x0, 1.0, P))
    x1, P1 = ekf_update(xp, Pp, z - H @ xp, H, R)
    np.testing.assert_allclose(track.x, x1, atol=1e-12)
    np.testing.assert_allclose(track.P, P1, atol=1e-12)


# --- covariances kept honest -----------------------------------------------------------------------


@pytest.mark.parametrize("model", [OWN_MODEL, CV_MODEL, BARGE_MODEL], ids=lambda m: m.name)
def test_process_noise_is_symmetric_psd_and_grows_with_dt(model) -> None:
    x = np.array([1.0, 2.0, 0.3, 0.5, 0.4, 0.1][: model.dim])
    q1, q2 = model.Q(x, 0.1, P), model.Q(x, 1.0, P)
    assert _psd_symmetric(q1) and _psd_symmetric(q2)
    assert np.trace(q2) > np.trace(q1)


def test_one_long_prediction_equals_many_short_ones() -> None:
    # Why ticks at any rate cannot change the estimate: CWNA discretisation composes exactly.
    track = Track(OWN_MODEL, np.array([0, 0, 1, 0.5, 0.2, 0.05]), np.eye(6) * 0.1, 0.0, P)
    x_long, P_long = track.predicted(2.0)
    for k in range(1, 21):
        x, Pk = track.predicted(k * 0.1)
        track.ekf.x, track.ekf.P, track.t = x, Pk, k * 0.1
    np.testing.assert_allclose(track.x, x_long, atol=1e-12)
    np.testing.assert_allclose(track.P, P_long, atol=1e-12)


@settings(derandomize=True, max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0.0, 2.0),
            st.floats(-5, 5),
            st.floats(-5, 5),
            st.floats(-math.pi, math.pi),
            st.booleans(),
        ),
        min_size=1,
        max_size=25,
    )
)
def test_covariance_stays_symmetric_psd_under_any_sequence(steps) -> None:
    own = OwnEstimator(P)
    own.update_fix(0.0, np.zeros(2), np.zeros(2))
    t = 0.0
    for dt, x, y, yaw, with_rate in steps:
        t += dt
        own.update_fix(t, np.array([x, y]), np.array([0.1, -0.1]), pos_std_m=0.5)
        own.update_heading(t, yaw, 0.01 if with_rate else None)
        assert own.track is not None
        assert _psd_symmetric(own.track.P)
        assert -math.pi <= own.track.x[4] < math.pi


def test_covariance_grows_during_a_dropout() -> None:
    own = _own_at(0.0, 0.0, 0.0, 0.0, 0.0)
    e0, e5 = own.estimate(0.0), own.estimate(5.0)
    assert e0 is not None and e5 is not None
    assert np.trace(e5.position_cov_m2) > 10 * np.trace(e0.position_cov_m2)


def test_predicting_does_not_mutate_the_track() -> None:
    own = _own_at(0.0, 0.0, 0.0, 1.0, 0.0)
    assert own.track is not None
    x, Pm = own.track.x.copy(), own.track.P.copy()
    e = own.estimate(3.0)
    assert e is not None and e.position_m[0] == pytest.approx(3.0)
    np.testing.assert_array_equal(own.track.x, x)
    np.testing.assert_array_equal(own.track.P, Pm)


# --- gating ---------------------------------------------------------------------------------------


def test_a_50_m_gps_jump_is_gated_until_the_prediction_can_explain_it() -> None:
    own = _own_at(0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(1, 11):
        assert own.update_fix(0.1 * k, np.array([0.0, 0.0]), np.zeros(2)) is Verdict.ACCEPTED
    verdicts = [own.update_fix(1.0 + 0.1 * k, np.array([50.0, 0.0]), np.zeros(2)) for k in range(1, 601)]
    first = verdicts.index(Verdict.ACCEPTED)
    assert Verdict.RESET not in verdicts  # the own track never restarts on a jumped fix
    assert first > 100  # held off for more than 10 s ...
    assert all(v is Verdict.ACCEPTED for v in verdicts[first:])  # ... until the covariance explains it
    e = own.estimate(61.0)
    assert e is not None and e.position_m[0] == pytest.approx(50.0, abs=0.5)


def test_a_persistent_neighbour_jump_restarts_its_track() -> None:
    track = NeighbourTrack(P, 0.0, np.zeros(2), np.zeros(2), np.eye(2) * 1e-4)
    verdicts = [track.update(0.1 * k, np.array([50.0, 0.0]), np.zeros(2), np.eye(2) * 1e-4) for k in range(1, 11)]
    assert verdicts == [Verdict.GATED] * 9 + [Verdict.RESET]
    assert track.estimate(1.0).position_m[0] == pytest.approx(50.0)


def test_a_single_jump_does_not_move_the_estimate() -> None:
    own = _own_at(0.0, 0.0, 0.0, 0.0, 0.0)
    own.update_fix(0.1, np.array([0.0, 0.0]), np.zeros(2))
    assert own.update_fix(0.2, np.array([0.0, 50.0]), np.zeros(2)) is Verdict.GATED
    assert own.update_fix(0.3, np.array([0.01, 0.0]), np.zeros(2)) is Verdict.ACCEPTED
    e = own.estimate(0.3)
    assert e is not None and np.linalg.norm(e.position_m) < 0.05


def test_gate_threshold_is_the_chi_square_quantile() -> None:
    assert gate_threshold(2, 0.99) == pytest.approx(9.2103, abs=1e-3)
    assert gate_threshold(1, 0.95) == pytest.approx(3.8415, abs=1e-3)


@pytest.mark.parametrize("dof", range(1, 25))
def test_chi_square_quantile_is_scipys_to_a_few_ulp(dof: int) -> None:
    from scipy.special import chdtri, chdtrc  # the reference (the core itself does not import scipy.special)

    for probability in (0.9, 0.95, 0.99, 0.999, 0.9999, 0.99999, 0.999999, 1 - 1e-9, 1 - 1e-12):
        got, want = chi_square_quantile(dof, probability), float(chdtri(dof, 1.0 - probability))
        assert abs(got - want) <= 5 * math.ulp(want), (dof, probability, got, want)
    for probability in (0.01, 0.1, 0.3, 0.5, 0.7):  # below the gates' range: the survival function at x is 1 - p
        got = chi_square_quantile(dof, probability)
        assert float(chdtrc(dof, got)) == pytest.approx(1.0 - probability, rel=1e-12), (dof, probability)


def test_chi_square_quantile_refuses_what_is_not_a_quantile() -> None:
    for dof, probability in ((0, 0.9), (2.5, 0.9), (2, 0.0), (2, 1.0), (2, math.nan)):
        with pytest.raises(ValueError):
            chi_square_quantile(dof, probability)  # type: ignore[arg-type]


# --- angles ---------------------------------------------------------------------------------------


def test_heading_residual_is_wrapped_across_pi() -> None:
    own = OwnEstimator(P)
    own.update_heading(0.0, math.radians(179.0), None)
    own.update_fix(0.0, np.zeros(2), np.zeros(2))
    for k in range(1, 6):
        assert own.update_heading(0.1 * k, math.radians(-179.0), None) is Verdict.ACCEPTED
    e = own.estimate(0.5)
    assert e is not None and e.heading_known
    # Converges across the cut (|yaw| near pi), never swings through 0.
    assert abs(abs(e.yaw_rad) - math.pi) < math.radians(2.5)


def test_first_heading_is_accepted_whatever_the_guess() -> None:
    own = _own_at(0.0, 0.0, 0.0, 0.0, 0.0)
    assert own.update_heading(0.1, -2.5, 0.0) is Verdict.ACCEPTED
    e = own.estimate(0.1)
    assert e is not None and e.yaw_rad == pytest.approx(-2.5, abs=0.05)



def _settled_heading(with_rate: bool) -> OwnEstimator:
    """An own track fixed at the origin, heading 0 for 3 s (a confident heading)."""
    own = _own_at(0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(1, 31):
        t = 0.1 * k
        own.update_fix(t, np.zeros(2), np.zeros(2))
        assert own.update_heading(t, 0.0, 0.0 if with_rate else None) is Verdict.ACCEPTED
    return own


@pytest.mark.parametrize("with_rate", [True, False])
def test_a_heading_refused_ten_times_in_a_row_restarts_the_heading_only(with_rate: bool) -> None:
    # The hull turned by 2.5 rad at once (a collision, a human): the gate refuses it at first,
    # then the heading restarts from the sensor; position and velocity keep their estimate.
    own = _settled_heading(with_rate)
    before = own.estimate(3.0)
    assert before is not None
    verdicts = []
    for k in range(1, P.reinit_after_rejects + 1):
        t = 3.0 + 0.1 * k
        own.update_fix(t, np.zeros(2), np.zeros(2))
        verdicts.append(own.update_heading(t, 2.5, 0.0 if with_rate else None))
    assert verdicts[:-1] == [Verdict.GATED] * (P.reinit_after_rejects - 1) and verdicts[-1] is Verdict.RESET
    after = own.estimate(4.0)
    assert after is not None
    assert after.yaw_rad == pytest.approx(2.5, abs=1e-9) and abs(after.yaw_rate_radps) < 0.05
    assert np.allclose(after.position_m, before.position_m, atol=0.01)
    assert np.allclose(after.velocity_mps, 0.0, atol=0.01)
    assert _psd_symmetric(own.track.P)
    assert own.update_heading(4.1, 2.5, 0.0 if with_rate else None) is Verdict.ACCEPTED  # and tracks from there



# A SITL tug's AHRS (t, ENU yaw, yaw rate) at 10 Hz as it reversed a 0.6 rad/s turn to turn in place the other
# way (configs/fig8-boats.toml with the paper's law, tug2, t = 33.0-36.2 s): -0.65 -> +0.65 rad/s in 0.6 s
REVERSAL = [(33.01, -0.7793, 0.0553), (33.11, -0.7693, 0.0272), (33.21, -0.7767, 0.0147), (33.31, -0.7741, 0.0),
            (33.41, -0.7634, 0.0131), (33.51, -0.7692, 0.0239), (33.61, -0.7595, 0.0246), (33.71, -0.7827, -0.1344),
            (33.81, -0.8316, -0.372), (33.91, -0.8964, -0.5198), (34.01, -0.9426, -0.558), (34.11, -1.0024, -0.5722),
            (34.21, -1.0603, -0.5744), (34.31, -1.1219, -0.5793), (34.41, -1.1778, -0.5774), (34.51, -1.2325, -0.5794),
            (34.61, -1.2866, -0.5955), (34.71, -1.3755, -0.6043), (34.81, -1.4066, -0.6451), (34.91, -1.4712, -0.5708),
            (35.01, -1.5237, -0.4466), (35.11, -1.5448, -0.2552), (35.21, -1.5331, -0.0153), (35.31, -1.47, 0.3133),
            (35.41, -1.4149, 0.5555), (35.51, -1.344, 0.6427), (35.61, -1.276, 0.6544), (35.71, -1.2343, 0.6544),
            (35.81, -1.1574, 0.6613), (35.91, -1.0775, 0.6552), (36.01, -0.9972, 0.6503), (36.11, -0.9652, 0.5787),
            (36.21, -0.897, 0.5113)]


@pytest.mark.parametrize("yaw_noise, fused", [(P.own_yaw_accel_psd, True), (0.05, False)])
def test_a_tug_that_reverses_its_turn_keeps_its_heading_fused(yaw_noise: float, fused: bool) -> None:
    # with the yaw noise of before session 9 (0.05 rad^2/s^3) the gate refused the reversal, and the heading
    # coasted on the old rate, up to 0.75 rad behind the sensor in the live core, until the restart
    own = OwnEstimator(EstimatorParams(own_yaw_accel_psd=yaw_noise))
    t0, yaw0, _ = REVERSAL[0]
    own.update_fix(t0 - 0.05, np.zeros(2), np.zeros(2))
    verdicts, worst = [], 0.0
    for t, yaw, rate in REVERSAL:
        own.update_fix(t, np.zeros(2), np.zeros(2))
        verdicts.append(own.update_heading(t, yaw, rate))
        estimate = own.estimate(t)
        assert estimate is not None
        worst = max(worst, abs(estimate.yaw_rad - yaw))
    if fused:
        assert verdicts == [Verdict.ACCEPTED] * len(REVERSAL) and worst < 0.1, worst
    else:
        assert verdicts.count(Verdict.GATED) >= 5 and worst > 0.5, worst


def test_a_heading_spike_is_refused_and_does_not_restart_the_heading() -> None:
    own = _settled_heading(True)
    for k in range(1, 31):  # a spike every third sample: never ten refusals in a row
        t = 3.0 + 0.1 * k
        own.update_fix(t, np.zeros(2), np.zeros(2))
        verdict = own.update_heading(t, 2.5 if k % 3 == 0 else 0.0, 0.0)
        assert verdict is (Verdict.GATED if k % 3 == 0 else Verdict.ACCEPTED)
    e = own.estimate(6.0)
    assert e is not None and abs(e.yaw_rad) < 0.01

def test_wrap_angle_range() -> None:
    for a in (-10.0, -math.pi, 0.0, math.pi, 7.0):
        assert -math.pi <= wrap_angle(a) < math.pi


# --- ordering -------------------------------------------------------------------------------------


def test_out_of_order_measurements_are_refused_small_reorders_tolerated() -> None:
    own = _own_at(1.0, 0.0, 0.0, 0.0, 0.0)
    assert own.update_fix(0.99, np.zeros(2), np.zeros(2)) is Verdict.ACCEPTED  # within the slack
    assert own.update_fix(0.5, np.zeros(2), np.zeros(2)) is Verdict.OUT_OF_ORDER
    track = NeighbourTrack(P, 2.0, np.zeros(2), np.zeros(2), np.eye(2) * 0.01)
    assert track.update(1.9, np.zeros(2), np.zeros(2), np.eye(2) * 0.01) is Verdict.OUT_OF_ORDER


# --- neighbours: latency compensation -------------------------------------------------------------


def test_neighbour_is_predicted_to_now() -> None:
    # A neighbour moving east at 0.3 m/s; its message is 0.3 s old when we look.
    track = NeighbourTrack(P, 0.0, np.array([0.0, 0.0]), np.array([0.3, 0.0]), np.eye(2) * 1e-4)
    for k in range(1, 11):
        track.update(0.1 * k, np.array([0.03 * k, 0.0]), np.array([0.3, 0.0]), np.eye(2) * 1e-4)
    e = track.estimate(1.3)
    assert e.position_m[0] == pytest.approx(0.39, abs=0.01)
    assert track.last().position_m[0] == pytest.approx(0.30, abs=0.01)


# --- barge ----------------------------------------------------------------------------------------


def test_turning_barge_is_predicted_on_an_arc() -> None:
    barge = BargeEstimator(P)
    v, r = 0.5, 0.1
    barge.update_pose(0.0, np.zeros(2), 0.0, np.array([v, 0.0]), r)
    e = barge.estimate(5.0)
    assert e is not None
    # Exact arc: radius v/r = 5 m, swept 0.5 rad.
    expect = np.array([5.0 * math.sin(0.5), 5.0 * (1 - math.cos(0.5))])
    np.testing.assert_allclose(e.position_m, expect, atol=0.05)
    assert e.yaw_rad == pytest.approx(0.5)
    np.testing.assert_allclose(e.velocity_mps, [v * math.cos(0.5), v * math.sin(0.5)], atol=1e-9)


def test_barge_tracks_a_steady_pose_stream_and_wraps_yaw() -> None:
    barge = BargeEstimator(P)
    yaw0 = math.pi - 0.05
    for k in range(30):
        t = 0.1 * k
        yaw = wrap_angle(yaw0 + 0.05 * t)
        assert barge.update_pose(t, np.array([0.0, 0.0]), yaw, np.zeros(2), 0.05) is Verdict.ACCEPTED
    e = barge.estimate(2.9)
    assert e is not None
    assert wrap_angle(e.yaw_rad - wrap_angle(yaw0 + 0.05 * 2.9)) == pytest.approx(0.0, abs=0.01)
    assert _psd_symmetric(barge.track.P)


def test_barge_jump_is_gated() -> None:
    barge = BargeEstimator(P)
    for k in range(5):
        barge.update_pose(0.1 * k, np.zeros(2), 0.0, np.zeros(2), 0.0)
    assert barge.update_pose(0.6, np.array([50.0, 0.0]), 0.0, np.zeros(2), 0.0) is Verdict.GATED
