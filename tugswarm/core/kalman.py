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
``P = F P F' + Q``) and update with filterpy's `update` (Joseph form, residual hook). `ekf_update`
is the procedural twin of that update; a test checks the two agree (filterpy's
``test_procedure_form`` idea).

State orders (ENU world frame, SI units, yaw counter-clockwise from +x):
- own tug (`OWN_MODEL`): ``[x, y, vx, vy, yaw, yaw_rate]``: constant velocity, constant turn rate.
- neighbour (`CV_MODEL`): ``[x, y, vx, vy]``.
- barge (`BARGE_MODEL`): ``[x, y, yaw, u, v, r]``, ``u, v`` body-frame surge/sway, ``r`` yaw rate.
  A barge moves like a rigid body: its velocity turns with it, so a turning barge is predicted on
  an arc, which a world-frame constant-velocity model would not do.

Pure: numpy, scipy.special and filterpy only. Textbook letters are allowed here (as in estimator.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from scipy.special import chdtri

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
    own_yaw_accel_psd: float = 0.05
    """Own tug: white-noise yaw acceleration spectral density [rad^2/s^3]."""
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


# ---------------------------------------------------------------------------------------------
# Models: f(x, dt), its Jacobian F(x, dt) and Q(x, dt, params). Constant-velocity blocks use the
# continuous white-noise acceleration discretisation: per axis [[dt^3/3, dt^2/2], [dt^2/2, dt]] * q.
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Model:
    """A process model: dimension, transition, its Jacobian, process noise, and the wrapped angle index."""

    name: str
    dim: int
    fx: Callable[[np.ndarray, float], np.ndarray]
    F: Callable[[np.ndarray, float], np.ndarray]
    Q: Callable[[np.ndarray, float, EstimatorParams], np.ndarray]
    angle_index: int | None
    linear: bool = False
    """``f(x) = F x`` exactly (then ``fx`` is not called)."""


_EYE4, _EYE6 = np.eye(4), np.eye(6)


def _own_F(x: np.ndarray, dt: float) -> np.ndarray:
    F = _EYE6.copy()
    F[0, 2] = F[1, 3] = F[4, 5] = dt
    return F


def _own_fx(x: np.ndarray, dt: float) -> np.ndarray:
    return _own_F(x, dt) @ x


def _put_cv(Q: np.ndarray, i: int, j: int, dt: float, q: float) -> None:
    # One axis of the white-noise-acceleration block, written in place (np.ix_ is slow).
    a, b, c = q * dt**3 / 3.0, q * dt**2 / 2.0, q * dt
    Q[i, i], Q[i, j], Q[j, i], Q[j, j] = a, b, b, c


def _own_Q(x: np.ndarray, dt: float, p: EstimatorParams) -> np.ndarray:
    Q = np.zeros((6, 6))
    _put_cv(Q, 0, 2, dt, p.own_accel_psd)
    _put_cv(Q, 1, 3, dt, p.own_accel_psd)
    _put_cv(Q, 4, 5, dt, p.own_yaw_accel_psd)
    return Q


def _cv_F(x: np.ndarray, dt: float) -> np.ndarray:
    F = _EYE4.copy()
    F[0, 2] = F[1, 3] = dt
    return F


def _cv_fx(x: np.ndarray, dt: float) -> np.ndarray:
    return _cv_F(x, dt) @ x


def _cv_Q(x: np.ndarray, dt: float, p: EstimatorParams) -> np.ndarray:
    Q = np.zeros((4, 4))
    _put_cv(Q, 0, 2, dt, p.neighbour_accel_psd)
    _put_cv(Q, 1, 3, dt, p.neighbour_accel_psd)
    return Q


def _barge_fx(x: np.ndarray, dt: float) -> np.ndarray:
    # Position integrates the body velocity rotated by the mid-step heading (second order in r dt).
    px, py, yaw, u, v, r = x
    m = yaw + 0.5 * r * dt
    c, s = math.cos(m), math.sin(m)
    return np.array([px + (c * u - s * v) * dt, py + (s * u + c * v) * dt, yaw + r * dt, u, v, r])


def _barge_F(x: np.ndarray, dt: float) -> np.ndarray:
    _px, _py, yaw, u, v, r = x
    m = yaw + 0.5 * r * dt
    c, s = math.cos(m), math.sin(m)
    dxdm = (-s * u - c * v) * dt  # d(px')/d(m)
    dydm = (c * u - s * v) * dt
    F = _EYE6.copy()
    F[0, 2], F[0, 3], F[0, 4], F[0, 5] = dxdm, c * dt, -s * dt, dxdm * 0.5 * dt
    F[1, 2], F[1, 3], F[1, 4], F[1, 5] = dydm, s * dt, c * dt, dydm * 0.5 * dt
    F[2, 5] = dt
    return F


def _barge_Q(x: np.ndarray, dt: float, p: EstimatorParams) -> np.ndarray:
    # Body-frame acceleration noise w: v_body += w dt, p_world += R(yaw) w dt^2/2. With R orthogonal
    # the position block stays q dt^3/3 I and the cross block is q dt^2/2 R: PSD by construction.
    yaw = x[2]
    c, s = math.cos(yaw), math.sin(yaw)
    Rm = np.array([[c, -s], [s, c]])
    q, qy = p.barge_accel_psd, p.barge_yaw_accel_psd
    Q = np.zeros((6, 6))
    Q[0:2, 0:2] = q * dt**3 / 3.0 * np.eye(2)
    Q[0:2, 3:5] = q * dt**2 / 2.0 * Rm
    Q[3:5, 0:2] = Q[0:2, 3:5].T
    Q[3:5, 3:5] = q * dt * np.eye(2)
    _put_cv(Q, 2, 5, dt, qy)
    return Q


OWN_MODEL = Model("own", 6, _own_fx, _own_F, _own_Q, angle_index=4, linear=True)
CV_MODEL = Model("cv", 4, _cv_fx, _cv_F, _cv_Q, angle_index=None, linear=True)
BARGE_MODEL = Model("barge", 6, _barge_fx, _barge_F, _barge_Q, angle_index=2)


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
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    I_KH = np.eye(len(x)) - K @ H
    return x + K @ y, _symmetric(I_KH @ P @ I_KH.T + K @ R @ K.T)  # P = (I-KH)P(I-KH)' + KRK'


_GATES: dict[tuple[int, float], float] = {}


def gate_threshold(dof: int, probability: float) -> float:
    """Chi-square quantile for ``dof`` degrees of freedom (cached; deterministic)."""
    key = (dof, probability)
    if key not in _GATES:
        _GATES[key] = float(chdtri(dof, 1.0 - probability))
    return _GATES[key]


# ---------------------------------------------------------------------------------------------
# Track: a filterpy EKF that knows when its state is valid
# ---------------------------------------------------------------------------------------------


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
        return bool(np.isfinite(self.ekf.x).all() and np.isfinite(self.ekf.P).all())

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
            x, P = ekf_predict(self.x, self.P, F @ self.x, F, Q)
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
        h = hx if hx is not None else (lambda s: Hm @ s)

        def residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            y = np.subtract(a, b)
            for i in angles:
                y[i] = wrap_angle(float(y[i]))
            return y

        # filterpy's update computes the innovation y and S^-1 anyway: run it from the prediction,
        # gate on its d2 = y' S^-1 y, and put the old state back if the gate refuses.
        ekf, x_old, P_old = self.ekf, self.ekf.x, self.ekf.P
        ekf.x, ekf.P = x_pred, P_pred
        ekf.update(z, HJacobian=lambda _s: Hm, Hx=h, R=R, residual=residual)
        y = ekf.y
        self.last_d2 = float(y @ ekf.SI @ y)
        if not (self.last_d2 <= gate_threshold(len(z), self.params.gate_probability)):
            ekf.x, ekf.P = x_old, P_old
            self.rejects[source] = self.rejects.get(source, 0) + 1
            if reinit is not None and self.rejects[source] >= self.params.reinit_after_rejects:
                x0, P0 = reinit()
                self._set(x0.copy(), _symmetric(P0))
                self.t = t
                self.rejects = {}
                return Verdict.RESET
            return Verdict.GATED
        self.rejects[source] = 0
        ekf.x_prior, ekf.P_prior = x_pred, P_pred
        self.t = max(self.t, t)
        self._set(np.asarray(ekf.x, dtype=float).reshape(-1), _symmetric(ekf.P))
        return Verdict.ACCEPTED
