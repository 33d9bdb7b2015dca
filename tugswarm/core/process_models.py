"""The estimators' process models: transition ``f(x, dt)``, its Jacobian ``F(x, dt)``, process noise ``Q``.

State orders (ENU world frame, SI units, yaw counter-clockwise from +x):

- own tug (`OWN_MODEL`): ``[x, y, vx, vy, yaw, yaw_rate]``: constant velocity, constant turn rate.
- neighbour (`CV_MODEL`): ``[x, y, vx, vy]``.
- barge (`BARGE_MODEL`): ``[x, y, yaw, u, v, r]``, ``u, v`` body-frame surge/sway, ``r`` yaw rate.
  A barge moves like a rigid body: its velocity turns with it, so a turning barge is predicted on
  an arc, which a world-frame constant-velocity model would not do.

Constant-velocity blocks use the continuous white-noise acceleration discretisation: per axis
``[[dt^3/3, dt^2/2], [dt^2/2, dt]] * q``, which composes exactly (one long prediction equals many
short ones). `tugswarm.core.kalman` runs the filters on them (and re-exports them).

Pure: numpy and math only. Textbook letters are allowed here (as in kalman.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from tugswarm.core.kalman import EstimatorParams

__all__ = ["Model", "OWN_MODEL", "CV_MODEL", "BARGE_MODEL"]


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


# The barge's model is nonlinear, so F and Q are rebuilt for every prediction: on Python floats
# (x.tolist(); numpy scalars cost several times more per operation) and one array per matrix.


def _barge_fx(x: np.ndarray, dt: float) -> np.ndarray:
    # Position integrates the body velocity rotated by the mid-step heading (second order in r dt).
    px, py, yaw, u, v, r = x.tolist()
    m = yaw + 0.5 * r * dt
    c, s = math.cos(m), math.sin(m)
    return np.array([px + (c * u - s * v) * dt, py + (s * u + c * v) * dt, yaw + r * dt, u, v, r])


def _barge_F(x: np.ndarray, dt: float) -> np.ndarray:
    _px, _py, yaw, u, v, r = x.tolist()
    m = yaw + 0.5 * r * dt
    c, s = math.cos(m), math.sin(m)
    dxdm = (-s * u - c * v) * dt  # d(px')/d(m)
    dydm = (c * u - s * v) * dt
    return np.array([
        [1.0, 0.0, dxdm, c * dt, -s * dt, dxdm * 0.5 * dt],
        [0.0, 1.0, dydm, s * dt, c * dt, dydm * 0.5 * dt],
        [0.0, 0.0, 1.0, 0.0, 0.0, dt],
        [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
    ])


def _barge_Q(x: np.ndarray, dt: float, p: EstimatorParams) -> np.ndarray:
    # Body-frame acceleration noise w: v_body += w dt, p_world += R(yaw) w dt^2/2. With R orthogonal
    # the position block stays q dt^3/3 I and the cross block is q dt^2/2 R: PSD by construction.
    yaw = float(x[2])
    c, s = math.cos(yaw), math.sin(yaw)
    q, qy = p.barge_accel_psd, p.barge_yaw_accel_psd
    a, h, d = q * dt**3 / 3.0, q * dt**2 / 2.0, q * dt  # position, cross (times R(yaw)), velocity
    ay, hy, dy = qy * dt**3 / 3.0, qy * dt**2 / 2.0, qy * dt  # yaw, yaw rate (as _put_cv)
    hc, hs = h * c, h * s
    return np.array([
        [a, 0.0, 0.0, hc, -hs, 0.0],
        [0.0, a, 0.0, hs, hc, 0.0],
        [0.0, 0.0, ay, 0.0, 0.0, hy],
        [hc, hs, 0.0, d, 0.0, 0.0],
        [-hs, hc, 0.0, 0.0, d, 0.0],
        [0.0, 0.0, hy, 0.0, 0.0, dy],
    ])


OWN_MODEL = Model("own", 6, _own_fx, _own_F, _own_Q, angle_index=4, linear=True)
CV_MODEL = Model("cv", 4, _cv_fx, _cv_F, _cv_Q, angle_index=None, linear=True)
BARGE_MODEL = Model("barge", 6, _barge_fx, _barge_F, _barge_Q, angle_index=2)
