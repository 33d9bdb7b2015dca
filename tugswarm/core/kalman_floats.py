"""Closed forms on Python floats under `tugswarm.core.kalman`: small inverses, the neighbours' update.

With matrices of 4x4 and smaller, numpy's and scipy's per-call overhead is most of the cost of a
Kalman step, so the hot parts run on Python floats:

- `small_inverse`: ``S^-1`` of an innovation covariance up to 4x4 in closed form (what filterpy's
  `update` gets from `scipy.linalg.inv`; see its docstring for the measured costs).
- `cv_update`, the neighbour tracks' update: a constant-velocity track measured in full (``H = I``:
  a neighbour's published position and velocity). Every neighbour message is one (19 neighbours at
  10 Hz: 190 a second per daemon), and `Track.update` spends about thirty numpy calls on it (~70 us
  CPU on the loaded 2-core machine). The same estimator on scalars, using the structure:

  - prediction ``F P F' + Q`` by 2x2 blocks (``F = [[I, dt I], [0, I]]``; ``Q`` the white-noise
    acceleration blocks of `tugswarm.core.process_models`, the same numbers);
  - ``S = P + R`` inverted by 2x2 blocks and the Schur complement (as `small_inverse`'s 4x4 form,
    using the symmetry), ``w = S^-1 y``, ``d2 = y' w`` and the gate, in `Track.update`'s order (a
    refused measurement costs the innovation only);
  - ``x + K y = x + P w``, and the posterior ``(I - K) P`` with ``I - K`` computed as ``R S^-1``
    (for ``H = I``: ``I - P S^-1 = (S - P) S^-1``), so nothing is subtracted and nothing cancels;
    its upper triangle, mirrored. For the optimal gain this equals filterpy's Joseph form
    ``(I-K) P (I-K)' + K R K'``; tests/core/test_kalman_floats.py holds it to filterpy's
    `ExtendedKalmanFilter.update` and to `Track.update` to round-off.

Pure: math, numpy, scipy. Textbook letters are allowed here (as in kalman.py). Matrices are lists of rows.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["small_inverse", "cv_update"]


def _inv2(m: list) -> list | None:
    (a, b), (c, d) = m
    det = a * d - b * c
    if not (det != 0.0 and math.isfinite(det)):  # an inf or NaN entry makes det inf or NaN
        return None
    r = 1.0 / det
    return [[d * r, -b * r], [-c * r, a * r]]


def _inv3(m: list) -> list | None:
    # The adjugate over the determinant (cofactors expanded along the first row).
    (a, b, c), (d, e, f), (g, h, i) = m
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    if not (det != 0.0 and math.isfinite(det)):
        return None
    r = 1.0 / det
    return [[A * r, (c * h - b * i) * r, (b * f - c * e) * r],
            [B * r, (a * i - c * g) * r, (c * d - a * f) * r],
            [C * r, (b * g - a * h) * r, (a * e - b * d) * r]]


def _inv4(m: list) -> list | None:
    # Blockwise with 2x2 blocks [[A, B], [C, D]] and the Schur complement M = D - C A^-1 B: both are
    # well conditioned for the symmetric positive definite S of a filter. A non-finite entry ends
    # in a non-finite determinant of A or of M.
    (a, b, c, d), (e, f, g, h), (i, j, k, l), (mm, n, o, p) = m
    Ai = _inv2([[a, b], [e, f]])
    if Ai is None:
        return None
    (w, x), (y, z) = Ai
    u00, u01, u10, u11 = w * c + x * g, w * d + x * h, y * c + z * g, y * d + z * h  # A^-1 B
    v00, v01, v10, v11 = i * w + j * y, i * x + j * z, mm * w + n * y, mm * x + n * z  # C A^-1
    Mi = _inv2([[k - (i * u00 + j * u10), l - (i * u01 + j * u11)],
                [o - (mm * u00 + n * u10), p - (mm * u01 + n * u11)]])
    if Mi is None:
        return None
    (q00, q01), (q10, q11) = Mi
    t00, t01 = -(u00 * q00 + u01 * q10), -(u00 * q01 + u01 * q11)  # top right: -A^-1 B M^-1
    t10, t11 = -(u10 * q00 + u11 * q10), -(u10 * q01 + u11 * q11)
    b00, b01 = -(q00 * v00 + q01 * v10), -(q00 * v01 + q01 * v11)  # bottom left: -M^-1 C A^-1
    b10, b11 = -(q10 * v00 + q11 * v10), -(q10 * v01 + q11 * v11)
    return [[w - (t00 * v00 + t01 * v10), x - (t00 * v01 + t01 * v11), t00, t01],  # A^-1 + A^-1 B M^-1 C A^-1
            [y - (t10 * v00 + t11 * v10), z - (t10 * v01 + t11 * v11), t10, t11],
            [b00, b01, q00, q01],
            [b10, b11, q10, q11]]


_CLOSED_FORM = {1: lambda m: [[1.0 / m[0][0]]] if m[0][0] != 0.0 and math.isfinite(m[0][0]) else None,
                2: _inv2, 3: _inv3, 4: _inv4}


def small_inverse(S: np.ndarray) -> np.ndarray:
    """``S^-1`` of a small innovation covariance (a new array); what filterpy's `update` gets from scipy.

    Up to 4x4 (every measurement in the core) in closed form on Python floats, larger with
    `numpy.linalg.inv`. Measured (CPU, load 3): 2x2 4 us, 4x4 8 us, where `scipy.linalg.inv` and
    `numpy.linalg.inv` take 9 us for any size; at load 12-20 scipy's took 60-90 us (its Python-level
    checks suffer most from a thrashed cache). Agrees with scipy to round-off (tests). A non-finite or
    singular ``S`` goes to `scipy.linalg.inv` itself, so it raises exactly what filterpy's `update`
    raised (ValueError, LinAlgError); scipy.linalg is imported then, not before (6 MB resident that a
    daemon does not otherwise need: `tugswarm.core.filterpy_import`).
    """
    inverse = _CLOSED_FORM.get(S.shape[0])
    if inverse is not None:
        out = inverse(S.tolist())
        if out is not None:
            return np.array(out)
    elif np.isfinite(S).all():
        return np.linalg.inv(S)
    import scipy.linalg  # here: only for a singular or non-finite S (see above)

    return scipy.linalg.inv(S)


def cv_update(
    x: list[float], P: list[list[float]], dt: float, q: float, z: list[float],
    r_pos: tuple[float, float, float], r_vel: float, gate: float,
) -> tuple[float, list[float] | None, list[list[float]] | None] | None:
    """Predict a constant-velocity track over ``dt`` and update it with a full-state measurement.

    Args:
        x: ``[x, y, vx, vy]`` at the track's time; ``P`` its (symmetric) covariance as rows.
        dt: time from the track to the measurement [s] (``<= 0``: no prediction, as `Track.predicted`).
        q: acceleration spectral density per axis (`process_models._put_cv`).
        z: the measured ``[x, y, vx, vy]``.
        r_pos: the measurement's position covariance ``(xx, xy, yy)``; ``r_vel`` the variance of each
            velocity component (uncorrelated with the position: the neighbours' noise model).
        gate: the largest squared Mahalanobis distance accepted.

    Returns:
        ``(d2, x_post, P_post)``, with ``None`` for both when ``d2`` is beyond the gate (nothing more is
        computed); ``None`` alone when ``S`` is singular or not finite (the caller falls back to the
        general update, which raises what filterpy raises).
    """
    p00, p01, p02, p03 = P[0]
    p11, p12, p13 = P[1][1:]
    p22, p23 = P[2][2:]
    p33 = P[3][3]
    x0, x1, x2, x3 = x
    if dt > 0.0:  # F P F' + Q by blocks (upper triangle; P is symmetric): see the module doc
        qa, qh, qd = q * dt**3 / 3.0, q * dt**2 / 2.0, q * dt
        d2t = dt * dt
        p00, p01, p11 = p00 + dt * (p02 + p02) + d2t * p22 + qa, p01 + dt * (p03 + p12) + d2t * p23, \
            p11 + dt * (p13 + p13) + d2t * p33 + qa
        p02, p03, p12, p13 = p02 + dt * p22 + qh, p03 + dt * p23, p12 + dt * p23, p13 + dt * p33 + qh
        p22, p33 = p22 + qd, p33 + qd
        x0, x1 = x0 + dt * x2, x1 + dt * x3
    rxx, rxy, ryy = r_pos
    # S = P + R, inverted by 2x2 blocks [[A, B], [B', D]] (symmetric: the upper triangle is enough).
    s00, s01, s11, s22, s23, s33 = p00 + rxx, p01 + rxy, p11 + ryy, p22 + r_vel, p23, p33 + r_vel
    s02, s03, s12, s13 = p02, p03, p12, p13
    det = s00 * s11 - s01 * s01
    if not (det != 0.0 and math.isfinite(det)):
        return None
    a00, a01, a11 = s11 / det, -s01 / det, s00 / det  # A^-1
    u00, u01 = a00 * s02 + a01 * s12, a00 * s03 + a01 * s13  # U = A^-1 B
    u10, u11 = a01 * s02 + a11 * s12, a01 * s03 + a11 * s13
    m00 = s22 - (s02 * u00 + s12 * u10)  # M = D - B' U (the Schur complement)
    m01 = s23 - (s02 * u01 + s12 * u11)
    m11 = s33 - (s03 * u01 + s13 * u11)
    det = m00 * m11 - m01 * m01
    if not (det != 0.0 and math.isfinite(det)):
        return None
    q00, q01, q11 = m11 / det, -m01 / det, m00 / det  # M^-1: the bottom-right block of S^-1
    t00, t01 = -(u00 * q00 + u01 * q01), -(u00 * q01 + u01 * q11)  # top right: -U M^-1
    t10, t11 = -(u10 * q00 + u11 * q01), -(u10 * q01 + u11 * q11)
    i00 = a00 - (t00 * u00 + t01 * u01)  # top left: A^-1 + U M^-1 U'
    i01 = a01 - (t00 * u10 + t01 * u11)
    i11 = a11 - (t10 * u10 + t11 * u11)
    y0, y1, y2, y3 = z[0] - x0, z[1] - x1, z[2] - x2, z[3] - x3
    w0 = i00 * y0 + i01 * y1 + t00 * y2 + t01 * y3  # w = S^-1 y
    w1 = i01 * y0 + i11 * y1 + t10 * y2 + t11 * y3
    w2 = t00 * y0 + t10 * y1 + q00 * y2 + q01 * y3
    w3 = t01 * y0 + t11 * y1 + q01 * y2 + q11 * y3
    d2 = y0 * w0 + y1 * w1 + y2 * w2 + y3 * w3
    if not (d2 <= gate):
        return d2, None, None
    xn = [x0 + p00 * w0 + p01 * w1 + p02 * w2 + p03 * w3,  # x + K y = x + P S^-1 y
          x1 + p01 * w0 + p11 * w1 + p12 * w2 + p13 * w3,
          x2 + p02 * w0 + p12 * w1 + p22 * w2 + p23 * w3,
          x3 + p03 * w0 + p13 * w1 + p23 * w2 + p33 * w3]
    # I - K = R S^-1 (rows 0-1: the position block of R times S^-1; rows 2-3: r_vel S^-1) ...
    g00, g01, g02, g03 = rxx * i00 + rxy * i01, rxx * i01 + rxy * i11, rxx * t00 + rxy * t10, rxx * t01 + rxy * t11
    g10, g11, g12, g13 = rxy * i00 + ryy * i01, rxy * i01 + ryy * i11, rxy * t00 + ryy * t10, rxy * t01 + ryy * t11
    g20, g21, g22, g23 = r_vel * t00, r_vel * t10, r_vel * q00, r_vel * q01
    g30, g31, g32, g33 = r_vel * t01, r_vel * t11, r_vel * q01, r_vel * q11
    # ... times P: the posterior (symmetric in exact arithmetic: its upper triangle, mirrored).
    n00 = g00 * p00 + g01 * p01 + g02 * p02 + g03 * p03
    n01 = g00 * p01 + g01 * p11 + g02 * p12 + g03 * p13
    n02 = g00 * p02 + g01 * p12 + g02 * p22 + g03 * p23
    n03 = g00 * p03 + g01 * p13 + g02 * p23 + g03 * p33
    n11 = g10 * p01 + g11 * p11 + g12 * p12 + g13 * p13
    n12 = g10 * p02 + g11 * p12 + g12 * p22 + g13 * p23
    n13 = g10 * p03 + g11 * p13 + g12 * p23 + g13 * p33
    n22 = g20 * p02 + g21 * p12 + g22 * p22 + g23 * p23
    n23 = g20 * p03 + g21 * p13 + g22 * p23 + g23 * p33
    n33 = g30 * p03 + g31 * p13 + g32 * p23 + g33 * p33
    Pn = [[n00, n01, n02, n03], [n01, n11, n12, n13], [n02, n12, n22, n23], [n03, n13, n23, n33]]
    return d2, xn, Pn
