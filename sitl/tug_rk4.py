"""The tug model's RK4 step (:func:`sitl.dynamics.rk4_tugs`) laid out for the fewest numpy calls.

Why this exists: at the fleet sizes the SITL runs (1-200 tugs) a numpy call costs about a microsecond
whatever its size, so an RK4 step costs what it *calls*, not what it computes. The reference
:func:`~sitl.dynamics.rk4_tugs` makes about 100 calls per step (four :func:`~sitl.dynamics.tug_derivative`
of ~22 each); this one makes about 30, with the same equations:

- every quantity a derivative needs sits in one row of a work array ``B`` (yaw, ``u v r``, ``nu_r``,
  ``|nu_r|``, ``cos psi``, ``sin psi``, the body-frame current, 1, the wrench);
- every term of :func:`~sitl.dynamics.nu_derivative` *and* of the kinematics ``R(psi) nu`` is a product of
  two such rows, so one pair of ``take`` calls and one multiply build all monomials, and one constant
  ``(6, K)`` matrix turns them into the full state derivative (the 3x17 matrix of
  :func:`~sitl.dynamics.coeffs` for ``nu_dot``, +-1 entries for ``x_dot, y_dot, psi_dot``);
- positions never enter a derivative, so a stage only updates the ``psi u v r`` rows; the matrix is
  pre-multiplied by the stage's step, so a stage's output is ``h k`` ready to add, and the four are
  combined by one ``(1, 4)`` matrix product.

Results agree with the reference to rounding (summation order differs; a test checks 1e-12); the model,
its parameters and its current handling are those of :mod:`sitl.dynamics`.

Pure: the work arrays belong to one :class:`TugRk4` (one per world), nothing is shared.
"""

from __future__ import annotations

import numpy as np

from sitl.dynamics import TugModelParams, coeffs

__all__ = ["TugRk4"]

# rows of the work array B
_PSI, _U, _V, _R, _UR, _VR, _R2, _AUR, _AVR, _AR, _COS, _SIN, _UC, _VC, _ONE, _TAU = range(16)
_ROWS = _TAU + 3

# the 17 monomials of nu_derivative, in coeffs()'s column order, as products of two named quantities
_DYN_TERMS = (("tau0", "1"), ("tau1", "1"), ("tau2", "1"), ("ur", "1"), ("vr", "1"), ("r", "1"),
              ("|ur|", "ur"), ("|vr|", "vr"), ("|r|", "r"), ("r", "v"), ("r", "r"), ("r", "u"), ("r", "vr"),
              ("r", "ur"), ("ur", "vr"), ("r", "vc"), ("r", "uc"))
# R(psi) [u, v]: x_dot = cos u - sin v, y_dot = sin u + cos v; psi_dot = r
_KIN_TERMS = ((0, ("cos", "u"), 1.0), (0, ("sin", "v"), -1.0), (1, ("sin", "u"), 1.0), (1, ("cos", "v"), 1.0),
              (2, ("r", "1"), 1.0))


def _layout(a: np.ndarray, current: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row indices ``(ia, ib)`` of the monomials in B and the (6, K) matrix mapping them to ``s_dot``.

    Without current ``nu_r = nu`` (B's ``u v r`` rows serve as ``nu_r``) and the current terms vanish;
    monomials that become the same product are merged (their coefficients add).
    """
    rows = {"u": _U, "v": _V, "r": _R, "|ur|": _AUR, "|vr|": _AVR, "|r|": _AR, "cos": _COS, "sin": _SIN,
            "1": _ONE, "tau0": _TAU, "tau1": _TAU + 1, "tau2": _TAU + 2}
    rows.update({"ur": _UR, "vr": _VR, "uc": _UC, "vc": _VC} if current else {"ur": _U, "vr": _V})
    terms: dict[tuple[int, int], np.ndarray] = {}

    def add(pair: tuple[str, str], column: np.ndarray) -> None:
        if pair[0] not in rows or pair[1] not in rows:  # a current term without current: zero
            return
        key = tuple(sorted((rows[pair[0]], rows[pair[1]])))
        terms[key] = terms.get(key, np.zeros(6)) + column

    for k, pair in enumerate(_DYN_TERMS):
        column = np.zeros(6)
        column[3:] = a[:, k]
        add(pair, column)
    for out_row, pair, sign in _KIN_TERMS:
        column = np.zeros(6)
        column[out_row] = sign
        add(pair, column)
    keys = sorted(terms)
    ia = np.array([k[0] for k in keys], dtype=np.intp)
    ib = np.array([k[1] for k in keys], dtype=np.intp)
    return ia, ib, np.ascontiguousarray(np.column_stack([terms[k] for k in keys]))


class TugRk4:
    """Classical RK4 of the tug model for ``n`` tugs, with its own work arrays.

    Same contract as :func:`sitl.dynamics.rk4_tugs`: state ``s`` (6, n) rows ``[x, y, psi, u, v, r]``,
    body wrench ``tau`` (3, n) and world current (2,) held over the step; returns the new state.
    """

    __slots__ = ("n", "_layouts", "_b", "_f", "_k", "_dt", "_scaled")

    def __init__(self, p: TugModelParams, n: int) -> None:
        a = coeffs(p)
        self.n = n
        # per current/no current: (ia and ib concatenated, K, the (6, K) matrix)
        self._layouts = {}
        for cur in (False, True):
            ia, ib, amat = _layout(a, cur)
            self._layouts[cur] = (np.concatenate((ia, ib)), len(ia), amat)
        self._b = np.zeros((_ROWS, n))
        self._b[_ONE] = 1.0
        self._f = np.empty((2 * max(k for _, k, _ in self._layouts.values()), n))
        self._k = np.empty((4, 6, n))
        self._dt = None
        self._scaled: dict[bool, tuple[np.ndarray, np.ndarray]] = {}

    def _derivative(self, i: int, iab: np.ndarray, k: int, amat: np.ndarray, rot: np.ndarray | None) -> None:
        """``h_i`` times the stage derivative into ``self._k[i]`` (``amat`` is pre-scaled by ``h_i``) from
        the ``psi u v r`` rows of B."""
        b = self._b
        np.cos(b[_PSI], out=b[_COS])
        np.sin(b[_PSI], out=b[_SIN])
        if rot is None:
            np.abs(b[_U:_R + 1], out=b[_AUR:_AR + 1])
        else:
            np.matmul(rot, b[_COS:_SIN + 1], out=b[_UC:_VC + 1])  # body-frame current
            np.subtract(b[_U:_V + 1], b[_UC:_VC + 1], out=b[_UR:_VR + 1])
            b[_R2] = b[_R]
            np.abs(b[_UR:_R2 + 1], out=b[_AUR:_AR + 1])
        f = self._f[:2 * k]
        b.take(iab, axis=0, out=f, mode="clip")  # both factors of every monomial in one call
        np.multiply(f[:k], f[k:], out=f[:k])
        np.matmul(amat, f[:k], out=self._k[i])

    def step(self, s: np.ndarray, tau: np.ndarray, current: np.ndarray, dt: float) -> np.ndarray:
        b, kk = self._b, self._k
        cur = bool(current[0] or current[1])
        iab, k, amat = self._layouts[cur]
        # the body-frame current [u_c, v_c] = [[cx, cy], [cy, -cx]] @ [cos, sin]
        rot = np.array([[current[0], current[1]], [current[1], -current[0]]]) if cur else None
        if dt != self._dt:
            self._dt, self._scaled = dt, {}
        scaled = self._scaled.get(cur)
        if scaled is None:  # the matrix times the stage step: each stage's output is h k, ready to add
            scaled = self._scaled[cur] = (np.ascontiguousarray(0.5 * dt * amat), np.ascontiguousarray(dt * amat))
        a_half, a_full = scaled
        b[_TAU:_TAU + 3] = tau
        b[_PSI:_R + 1] = s[2:6]
        self._derivative(0, iab, k, a_half, rot)  # dt/2 k1
        np.add(s[2:6], kk[0, 2:6], out=b[_PSI:_R + 1])
        self._derivative(1, iab, k, a_half, rot)  # dt/2 k2
        np.add(s[2:6], kk[1, 2:6], out=b[_PSI:_R + 1])
        self._derivative(2, iab, k, a_full, rot)  # dt k3
        np.add(s[2:6], kk[2, 2:6], out=b[_PSI:_R + 1])
        self._derivative(3, iab, k, a_full, rot)  # dt k4
        incr = _WEIGHTS @ kk.reshape(4, -1)  # dt/6 (k1 + 2 k2 + 2 k3 + k4) from the h k above
        return s + incr.reshape(6, -1)


_WEIGHTS = np.array([[1.0 / 3.0, 2.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0]])
