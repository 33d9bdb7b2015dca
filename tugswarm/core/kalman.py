"""The Kalman machinery under `tugswarm.core.estimator`: models, gated tracks, procedural forms.

Every estimate in the core is a filterpy `ExtendedKalmanFilter` wrapped in a `Track` that also knows
*when* its state is valid. The predict -> update cycle (filterpy's vocabulary: ``x`` state, ``P``
covariance, ``F`` transition Jacobian, ``Q`` process noise, ``H`` measurement Jacobian, ``R``
measurement noise, ``y`` innovation, ``S`` its covariance):

- A track's state always refers to the time of its last measurement, ``track.t``. Asking for the
  state at a later time (`Track.predicted`) propagates a *copy*; nothing is mutated. Because the
  models use continuous white-noise acceleration, predicting 0 -> 2 in one step equals 0 -> 1 -> 2
  (exactly for the linear models), so ticks at any rate cannot change the estimate. This is also
  the latency compensation: a neighbour's message stamped ``t_msg`` updates the track at ``t_msg``
  and is predicted to "now".
- A measurement older than the track (``t < track.t``) cannot be fused without a smoother; it is
  refused as out of order (the caller counts it). Duplicates are the caller's business (by seq).
- Every measurement is gated before it touches the filter: the squared Mahalanobis distance
  ``d2 = y' S^-1 y`` must be below the chi-square quantile for ``gate_probability``. A 50 m GPS
  jump on a track with a 0.1 m sigma is refused. After ``reinit_after_rejects`` consecutive
  refusals the track restarts from the measurement (the sensor was right and the filter wrong, or
  the vehicle really moved); the caller sees ``Verdict.RESET``.
- Angles live in the state wrapped to [-pi, pi); residuals of angles are wrapped (+179 deg
  measured against a prior of -179 deg is a 2 deg innovation, not 358 deg).
- ``P`` is kept symmetric after every step (filterpy's Joseph-form update keeps it PSD; the
  symmetrisation removes round-off asymmetry), and ``Q`` comes from the spectral densities in
  `EstimatorParams`, so the covariance grows honestly during a dropout.

filterpy's `ExtendedKalmanFilter.predict` only applies a linear ``F x`` (its docs say to override
``predict_x`` for a nonlinear model). We predict with the procedural `ekf_predict` (``x = f(x, dt)``,
``P = F P F' + Q``). The update is filterpy's `update`, equation for equation (Joseph form, the same
products in the same order, the residual hook), run here on the filterpy EKF's own ``x``, ``P``,
``y``, ``S``, ``SI``, ``K``, with two changes that only cost less: `small_inverse` instead of
`scipy.linalg.inv` (whose argument checks and dispatch are the slowest part of filterpy's method on
a loaded machine), and no `deepcopy` of ``z`` or copies of the posterior. It also stops at the gate:
a refused measurement costs the innovation only. The core runs about a dozen updates per 10 Hz
period (bench/bench_core.py: a track update went from ~60 to ~43 us CPU on the 2-core machine at
load 3). `ekf_update` is the procedural twin; tests check both against filterpy's `update`
(filterpy's ``test_procedure_form`` idea).

The neighbour tracks take `Track.update_full_cv` instead: a constant-velocity track measured in
full (``H = I``), the same estimator in closed form on Python floats
(`tugswarm.core.kalman_floats.cv_update`, equal to round-off; ~24 instead of ~74 us CPU per
neighbour message at load 5). The state still lives in the track's filterpy EKF.

State orders and the models themselves: `tugswarm.core.process_models` (re-exported here).

The gate's chi-square quantile is `chi_square_quantile` (closed-form series, no scipy: importing
``scipy.special`` for it cost a daemon 12 MB resident; within 5 ulp of ``scipy.special.chdtri``, tests).

Pure: math, numpy and filterpy only. Textbook letters are allowed here (as in estimator.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import numpy as np

from tugswarm.core.filterpy_import import ExtendedKalmanFilter  # filterpy's, without scipy.stats (memory)
from tugswarm.core.kalman_floats import cv_update, small_inverse
from tugswarm.core.process_models import BARGE_MODEL, CV_MODEL, OWN_MODEL, Model

__all__ = [
    "EstimatorParams",
    "Model",
    "OWN_MODEL",
    "CV_MODEL",
    "BARGE_MODEL",
    "Verdict",
    "Track",
    "ekf_predict",
    "ekf_update",
    "gate_threshold",
    "chi_square_quantile",
    "small_inverse",
    "wrap_angle",
]

_TWO_PI = 2.0 * math.pi


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % _TWO_PI - math.pi


@dataclass(frozen=True, slots=True, kw_only=True)
class EstimatorParams:
    """Noise model and gating of every estimator in the core. Spectral densities are per axis."""

    own_accel_psd: float = 0.02
    """Own tug: white-noise acceleration spectral density [m^2/s^3]."""
    own_yaw_accel_psd: float = 0.5
    """Own tug: white-noise yaw acceleration spectral density [rad^2/s^3]. 0.5 since session 9 (0.05 before):
    a SITL tug reverses a 0.6 rad/s turn in 0.6 s, up to 4 rad/s^2 (0.4 rad/s in one 10 Hz step; Rover slews
    its target rate at ATC_STR_ACC_MAX = 120 deg/s^2), and at 0.05 the gate refused nine AHRS headings in a
    row as it did, the filter's heading falling up to 0.7 rad behind until the restart (configs/fig8-boats.toml:
    75 refusals on one tug; tests/core/test_estimator.py replays one reversal). At 0.5 a step's rate change has
    a sigma of 0.22 rad/s: no refusal in the same logs, the heading within 0.07 rad of the sensor."""
    neighbour_accel_psd: float = 0.05
    """Neighbour tracks: acceleration spectral density [m^2/s^3] (a neighbour's manoeuvres are unknown)."""
    barge_accel_psd: float = 0.005
    """Barge: body-frame acceleration spectral density [m^2/s^3]."""
    barge_yaw_accel_psd: float = 0.001
    """Barge: yaw acceleration spectral density [rad^2/s^3]."""
    gps_pos_std_m: float = 0.1
    """Own position noise when the receiver reports no accuracy [m, 1 sigma]."""
    gps_vel_std_mps: float = 0.1
    """Own ground-velocity noise [m/s, 1 sigma]."""
    heading_std_rad: float = 0.05
    """Own heading (AHRS yaw) noise [rad]."""
    yaw_rate_std_radps: float = 0.05
    """Own yaw-rate noise [rad/s]."""
    neighbour_vel_std_mps: float = 0.1
    """A neighbour's reported velocity noise [m/s] (its message has no velocity covariance)."""
    min_pos_std_m: float = 0.02
    """Floor of any position sigma taken from a message (a zero covariance would freeze a track) [m]."""
    barge_pos_std_m: float = 0.1
    """Barge position noise when its message reports no covariance [m]."""
    barge_yaw_std_rad: float = 0.03
    """Barge yaw noise when unreported [rad]."""
    barge_vel_std_mps: float = 0.05
    """Barge velocity noise [m/s]."""
    barge_yaw_rate_std_radps: float = 0.02
    """Barge yaw-rate noise [rad/s]."""
    init_vel_std_mps: float = 1.0
    """Initial velocity sigma of a new track when the first message has no velocity sigma [m/s]."""
    gate_probability: float = 0.9999
    """Chi-square gate: a measurement is refused if its d2 exceeds this quantile."""
    reinit_after_rejects: int = 10
    """Consecutive refusals after which a track restarts from the measurement."""

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
        if not self.gate_probability < 1.0:
            raise ValueError(f"gate_probability: must be < 1, got {self.gate_probability!r}")


_EYE = {4: np.eye(4), 6: np.eye(6)}  # filterpy's _I of each state dimension


# ---------------------------------------------------------------------------------------------
# Procedural forms (pure: new arrays out, nothing mutated)
# ---------------------------------------------------------------------------------------------


def _symmetric(P: np.ndarray) -> np.ndarray:
    return 0.5 * (P + P.T)


def ekf_predict(x: np.ndarray, P: np.ndarray, fx: np.ndarray, F: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """EKF prediction given ``fx = f(x)`` and its Jacobian: ``x = f(x)``, ``P = F P F' + Q``."""
    return fx.copy(), _symmetric(F @ P @ F.T + Q)


def ekf_update(
    x: np.ndarray, P: np.ndarray, y: np.ndarray, H: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """EKF update with innovation ``y = residual(z, h(x))`` (Joseph form, as filterpy's `update`)."""
    PHT = P @ H.T
    K = PHT @ small_inverse(H @ PHT + R)
    I_KH = np.eye(len(x)) - K @ H
    return x + K @ y, _symmetric(I_KH @ P @ I_KH.T + K @ R @ K.T)  # P = (I-KH)P(I-KH)' + KRK'


_GATES: dict[tuple[int, float], float] = {}


def gate_threshold(dof: int, probability: float) -> float:
    """Chi-square quantile for ``dof`` degrees of freedom (cached; deterministic)."""
    key = (dof, probability)
    if key not in _GATES:
        _GATES[key] = chi_square_quantile(dof, probability)
    return _GATES[key]


def chi_square_quantile(dof: int, probability: float) -> float:
    """The ``x`` with ``P(X <= x) = probability`` for ``X`` chi-square with ``dof`` (an integer >= 1) degrees of freedom.

    What ``scipy.special.chdtri(dof, 1 - probability)`` returns (within 5 ulp for probabilities 0.9 to
    1 - 1e-12 and dof 1-24; tests/core/test_estimator.py), without importing scipy.special (12 MB of a
    daemon's resident memory, for a handful of numbers computed once). The distribution function of an
    integer dof has a closed form (`_chi2_log_sf`: a finite sum, with ``erfc`` for odd dof) and is
    monotone, so the quantile is found by bisection to the last bit: deterministic, ~80 us, once per
    (dof, probability) (`gate_threshold` caches it). Above the median the survival function is used
    (the gates: its terms are all positive, no cancellation), below it the series of the lower
    incomplete gamma function.
    """
    if not (isinstance(dof, int) and dof >= 1 and 0.0 < probability < 1.0):
        raise ValueError(f"chi_square_quantile: need an integer dof >= 1 and 0 < probability < 1, got {dof!r}, {probability!r}")
    upper = probability >= 0.5
    log_target = math.log(1.0 - probability) if upper else math.log(probability)

    def below_quantile(x: float) -> bool:
        return _chi2_log_sf(dof, x) > log_target if upper else _chi2_log_cdf(dof, x) < log_target

    lo, hi = 0.0, float(dof)
    while below_quantile(hi):
        lo, hi = hi, 2.0 * hi
    while True:  # bisection until lo and hi are adjacent floats
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            return hi
        if below_quantile(mid):
            lo = mid
        else:
            hi = mid


def _chi2_log_sf(dof: int, x: float) -> float:
    """``log P(X > x)``, chi-square with integer ``dof``: ``e^(-x/2) sum_i (x/2)^i / i!`` for even dof,
    ``erfc(sqrt(x/2)) + e^(-x/2) sum_i (x/2)^(i-1/2) / Gamma(i+1/2)`` for odd."""
    h = 0.5 * x
    if dof % 2 == 0:
        term = total = 1.0
        for i in range(1, dof // 2):
            term *= h / i
            total += term
        return math.log(total) - h
    tail = math.erfc(math.sqrt(h))
    if dof > 1:
        term = total = math.sqrt(h) / math.gamma(1.5)
        for i in range(2, (dof + 1) // 2):
            term *= h / (i - 0.5)
            total += term
        tail += math.exp(-h) * total
    return math.log(tail) if tail > 0.0 else -math.inf


def _chi2_log_cdf(dof: int, x: float) -> float:
    """``log P(X <= x)``: the lower incomplete gamma series ``(x/2)^a e^(-x/2) / Gamma(a+1) sum_n (x/2)^n / ((a+1)...(a+n))``, a = dof/2."""
    a, h = 0.5 * dof, 0.5 * x
    if h == 0.0:
        return -math.inf
    term = total = 1.0
    n = 0
    while term > 1e-17 * total:
        n += 1
        term *= h / (a + n)
        total += term
    return a * math.log(h) - h - math.lgamma(a + 1.0) + math.log(total)


# ---------------------------------------------------------------------------------------------
# Track: a filterpy EKF that knows when its state is valid
# ---------------------------------------------------------------------------------------------


def _all_finite(x: list[float], P: list[list[float]]) -> bool:
    """`Track.finite` on a state and covariance as Python lists (one sum first, as there; exact if it overflowed)."""
    return math.isfinite(sum(x) + sum(map(sum, P))) or (
        all(map(math.isfinite, x)) and all(all(map(math.isfinite, row)) for row in P))


class Verdict(Enum):
    """What happened to a measurement offered to a track."""

    ACCEPTED = "accepted"
    GATED = "gated"
    """Refused: its Mahalanobis distance was beyond the gate."""
    OUT_OF_ORDER = "out_of_order"
    """Refused: older than the track's state."""
    RESET = "reset"
    """Accepted by restarting the track after too many consecutive refusals."""

    @property
    def used(self) -> bool:
        return self in (Verdict.ACCEPTED, Verdict.RESET)


class Track:
    """One estimated object: a filterpy `ExtendedKalmanFilter` plus the time its state refers to.

    Attributes:
        x: state at time ``t`` (shape (dim,)), order given by the model (module docstring).
        P: covariance at ``t`` (dim, dim).
        t: time of the last accepted measurement [s].
        model: the process model.
        rejects: consecutive gate refusals, per measurement source.
        last_d2: squared Mahalanobis distance of the last measurement offered.
        ekf: the filterpy EKF holding ``x`` and ``P``; its ``y``, ``S``, ``SI``, ``z`` are those of the
            last measurement offered, ``K``, ``x_prior``, ``P_prior`` of the last one accepted.
    """

    __slots__ = ("model", "params", "ekf", "t", "rejects", "last_d2", "_fq")

    def __init__(self, model: Model, x0: np.ndarray, P0: np.ndarray, t: float, params: EstimatorParams) -> None:
        self.model = model
        self.params = params
        self.ekf = ExtendedKalmanFilter(dim_x=model.dim, dim_z=model.dim)
        self.t = t
        self.rejects: dict[str, int] = {}
        self.last_d2 = 0.0
        self._fq: tuple[float, np.ndarray, np.ndarray] | None = None  # (dt, F, Q) of a linear model, reused
        self._set(np.asarray(x0, dtype=float).copy(), _symmetric(np.asarray(P0, dtype=float)))

    @property
    def x(self) -> np.ndarray:
        return self.ekf.x

    @property
    def P(self) -> np.ndarray:
        return self.ekf.P

    @property
    def finite(self) -> bool:
        """False if a NaN or infinity got into ``x`` or ``P`` (then only a restart helps)."""
        x, P = self.ekf.x, self.ekf.P
        # Checked before every update of a track that can restart: one reduction per array first (a
        # sum is finite only if every entry is); only a sum that overflowed needs the exact test.
        return math.isfinite(x.sum() + P.sum()) or bool(np.isfinite(x).all() and np.isfinite(P).all())

    def _set(self, x: np.ndarray, P: np.ndarray) -> None:
        if self.model.angle_index is not None:
            x[self.model.angle_index] = wrap_angle(float(x[self.model.angle_index]))
        self.ekf.x = x
        self.ekf.P = P

    def predicted(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The state and covariance propagated to ``t`` (copies; ``t`` before ``self.t`` gives the current ones)."""
        dt = t - self.t
        if dt <= 0.0:
            return self.x.copy(), self.P.copy()
        m = self.model
        if m.linear:  # F and Q depend on dt only; ticks and messages mostly repeat the same dt
            if self._fq is None or self._fq[0] != dt:
                self._fq = (dt, m.F(self.x, dt), m.Q(self.x, dt, self.params))
            _, F, Q = self._fq
            x, P = F @ self.x, _symmetric(F @ self.P @ F.T + Q)  # ekf_predict, without copying F x
        else:
            x, P = ekf_predict(self.x, self.P, m.fx(self.x, dt), m.F(self.x, dt), m.Q(self.x, dt, self.params))
        if m.angle_index is not None:
            x[m.angle_index] = wrap_angle(float(x[m.angle_index]))
        return x, P

    def predicted_state(self, t: float) -> np.ndarray:
        """The state alone propagated to ``t`` (no covariance: cheaper, for positions only)."""
        dt = t - self.t
        if dt <= 0.0:
            return self.x.copy()
        m = self.model
        return m.F(self.x, dt) @ self.x if m.linear else m.fx(self.x, dt)

    def _refused(self, t: float, reinit: Callable[[], tuple[np.ndarray, np.ndarray]] | None, source: str) -> Verdict:
        # A measurement beyond the gate: counted per source; too many in a row restart the track.
        self.rejects[source] = self.rejects.get(source, 0) + 1
        if reinit is not None and self.rejects[source] >= self.params.reinit_after_rejects:
            x0, P0 = reinit()
            self._set(x0.copy(), _symmetric(P0))
            self.t = t
            self.rejects = {}
            return Verdict.RESET
        return Verdict.GATED

    def update(
        self,
        t: float,
        z: np.ndarray,
        H: np.ndarray | Callable[[np.ndarray], np.ndarray],
        R: np.ndarray,
        hx: Callable[[np.ndarray], np.ndarray] | None = None,
        angles: tuple[int, ...] = (),
        reinit: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None,
        source: str = "z",
        select: slice | None = None,
    ) -> Verdict:
        """Gate and fuse measurement ``z`` taken at ``t``.

        Args:
            t: measurement time [s].
            z: measurement vector.
            H: measurement Jacobian, or a function of the predicted state returning it (nonlinear ``h``).
            R: measurement noise covariance.
            hx: measurement function; ``None`` means ``H @ x``.
            angles: indices of ``z`` that are angles (their residuals are wrapped).
            reinit: builds ``(x0, P0)`` from this measurement; used after too many refusals. Without
                one, the gate only opens as the prediction's covariance grows (a held-off jump is
                accepted once the track is uncertain enough to explain it).
            source: which sensor this is; consecutive refusals are counted per source (a heading
                accepted between two refused positions must not clear the position's count).
            select: when ``H`` is the rows ``select`` of the identity (the measurement is a slice
                of the state: the own fix, heading, the barge pose), those rows: the products with
                ``H`` (``P H'``, ``H P H'``, ``H x``, ``K H``) are then taken by slicing instead of
                matrix products. The same numbers: a product with a 0/1 selection matrix adds exact
                zeros to the one selected entry (only an entry that is itself ``-0.0`` could come
                out as ``+0.0`` of the product; ``I - K H`` is equal bit for bit either way).

        Returns:
            The verdict; the track changes only when it is ``ACCEPTED`` or ``RESET``.
        """
        if t < self.t:
            return Verdict.OUT_OF_ORDER
        if reinit is not None and not self.finite:  # corrupted: nothing to gate against
            x0, P0 = reinit()
            self._set(x0.copy(), _symmetric(P0))
            self.t, self.rejects = t, {}
            return Verdict.RESET
        x_pred, P_pred = self.predicted(t)
        Hm = H(x_pred) if callable(H) else H
        # filterpy's update (module doc), split at the gate: the innovation y, S and S^-1 first
        # (d2 = y' S^-1 y needs nothing more), the gain and the Joseph-form covariance only for a
        # measurement the gate lets through.
        if select is not None:
            PHT = P_pred[:, select].copy()  # = P_pred @ Hm.T (see select), C-contiguous as the product is
            S = PHT[select] + R
            hxp = x_pred[select]
        else:
            PHT = P_pred @ Hm.T
            S = Hm @ PHT + R
            hxp = hx(x_pred) if hx is not None else Hm @ x_pred
        SI = small_inverse(S)
        y = np.subtract(z, hxp)
        for i in angles:
            y[i] = wrap_angle(float(y[i]))
        ekf = self.ekf
        ekf.y, ekf.S, ekf.SI, ekf.z = y, S, SI, z  # diagnostics of the last measurement offered
        ekf._log_likelihood = ekf._likelihood = ekf._mahalanobis = None  # filterpy: recompute from y, S
        self.last_d2 = float(y @ SI @ y)
        if not (self.last_d2 <= gate_threshold(len(z), self.params.gate_probability)):
            return self._refused(t, reinit, source)
        K = PHT @ SI
        if select is not None:
            I_KH = _EYE[self.model.dim].copy()
            I_KH[:, select] -= K  # = I - K @ Hm: the selected columns, the others 1 - 0 and 0 - 0
        else:
            I_KH = _EYE[self.model.dim] - K @ Hm
        P_post = I_KH @ P_pred @ I_KH.T + K @ R @ K.T  # P = (I-KH)P(I-KH)' + KRK' (filterpy's order)
        self.rejects[source] = 0
        ekf.K, ekf.x_prior, ekf.P_prior = K, x_pred, P_pred
        self.t = max(self.t, t)
        self._set(x_pred + K @ y, _symmetric(P_post))
        ekf.x_post, ekf.P_post = ekf.x, ekf.P  # filterpy copies; nothing here mutates them in place
        return Verdict.ACCEPTED

    def update_full_cv(
        self,
        t: float,
        z: list[float],
        r_pos: tuple[float, float, float],
        r_vel: float,
        reinit: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None,
        source: str = "z",
    ) -> Verdict:
        """`update` of a `CV_MODEL` track measured in full (``H = I``), on Python floats.

        The same gate, verdicts, reject counting and restart as ``update(t, z, eye(4), R, ...)``
        with ``R = [[Rpos, 0], [0, r_vel I]]``, by `tugswarm.core.kalman_floats.cv_update` (equal
        to round-off, a quarter of the cost: this is every neighbour message). Only ``x``, ``P``
        and `last_d2` are kept: the filterpy EKF's diagnostics (``y``, ``S``, ``K``, priors) are
        left as the last `update` set them. A singular or non-finite ``S`` goes through `update`
        itself, so it raises what filterpy's `update` raised.

        Args:
            z: ``[x, y, vx, vy]`` measured at ``t``.
            r_pos: its position covariance ``(xx, xy, yy)``; ``r_vel``: each velocity's variance.
        """
        if self.model is not CV_MODEL:
            raise ValueError(f"update_full_cv: needs a {CV_MODEL.name!r} track, got {self.model.name!r}")
        if t < self.t:
            return Verdict.OUT_OF_ORDER
        ekf = self.ekf
        x0, P0 = ekf.x.tolist(), ekf.P.tolist()
        if reinit is None or _all_finite(x0, P0):  # (= self.finite, on the lists) else corrupted: update restarts it
            gate = gate_threshold(4, self.params.gate_probability)
            out = cv_update(x0, P0, t - self.t, self.params.neighbour_accel_psd, z, r_pos, r_vel, gate)
            if out is not None:
                self.last_d2, x, P = out
                if x is None:
                    return self._refused(t, reinit, source)
                self.rejects[source] = 0
                self.t = max(self.t, t)
                ekf.x, ekf.P = np.array(x), np.array(P)
                return Verdict.ACCEPTED
        (rxx, rxy, ryy) = r_pos
        R = np.array([[rxx, rxy, 0.0, 0.0], [rxy, ryy, 0.0, 0.0], [0.0, 0.0, r_vel, 0.0], [0.0, 0.0, 0.0, r_vel]])
        return self.update(t, np.array(z), _EYE[4], R, reinit=reinit, source=source)
