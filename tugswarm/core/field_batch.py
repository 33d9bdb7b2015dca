"""The field for all robots at once: what simulations and studies call.

Same functions as :func:`tugswarm.core.field.potential` (see that module for the definitions and
the inside-hull / collision-state behaviour), evaluated for N robots in O(N): a cell list finds
the pairs within ``neighbour_range`` (:mod:`tugswarm.core.field_pairs`) and every pair quantity is
a numpy array over pairs, accumulated per robot with ``np.add.at`` (sums, exactly
``np.bincount``'s) and ``np.multiply.at`` (products). :class:`BatchField` is the same evaluation
for a simulation: a Verlet neighbour list and scratch arrays kept from one step to the next.

Algebra differs from the one-robot path in one place: the repulsion uses
``beta^(1/kappa - 1) grad beta = beta^(1/kappa) sum_j (b'_j / b_j) grad d_j`` (exact for
``beta > 0``; only non-collision robots use it), which avoids the per-robot product over "all
obstacles but j". The results agree with :func:`potential` to rounding (tests: 1e-12).

Determinism: pairs are sorted by ``(i, j)`` and per-pair arithmetic is elementwise (+ - * / sqrt),
so robot ``i``'s result depends bit for bit on its own neighbours only, never on where the other
robots are, on how the search found the pairs, or on whether a Verlet list was used.

Memory: the arithmetic runs in place in named scratch arrays. A fresh large numpy temporary costs
a page fault per 4 KiB once glibc has handed the memory back to the kernel, which on the shared
VM this was tuned on costs about as much as the arithmetic itself; :class:`BatchField` keeps its
scratch, so its steady state allocates only its results.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tugswarm.core.field_pairs import (
    QUERY_SLACK,
    Pairs,
    Scratch,
    candidate_pairs,
    check_positions,
    neighbour_pairs,
    pairs_in_range,
    xy_columns,
)
from tugswarm.core.field_params import FieldParams
from tugswarm.core.field_terms import BETA_COLLISION, SD_TINY, obstacle_function
from tugswarm.core.geometry import Hull

__all__ = ["BatchField", "neighbour_pairs", "potential_batch"]

# Earlier private names, which tugswarm.core.laws imports to run this evaluation over its own
# (grouped) pair lists; the public ones live in tugswarm.core.field_pairs.
_QUERY_SLACK = QUERY_SLACK
_Scratch = Scratch
_in_range = pairs_in_range

# ------------------------------------------------------------------------- the field
def potential_batch(
    positions: Any, hull: Hull, params: FieldParams
) -> tuple[np.ndarray, np.ndarray]:
    """``phi_i`` and ``grad_i phi_i`` for every robot (each sees only neighbours within range).

    Args:
        positions: (N, 2) robot positions in the barge body frame (m), finite.
        hull: the barge outline.
        params: field parameters (validated against ``hull`` once, by the caller).

    Returns:
        ``(phi (N,), grad (N, 2))``, equal to :func:`~tugswarm.core.field.potential` of each robot
        with the others as neighbours, to rounding.

    Raises:
        ValueError: naming ``positions`` if not a finite (N, 2) array.
    """
    x, y = xy_columns(check_positions(positions))
    i, j = candidate_pairs(x, y, params.neighbour_range * (1.0 + QUERY_SLACK))
    work = Scratch()
    return _field(x, y, hull, params, pairs_in_range(x, y, i, j, params, work), work)


class BatchField:
    """:func:`potential_batch` for a simulation: same results, bit for bit, with a Verlet list.

    It keeps the candidate pairs within ``neighbour_range + skin_m`` of the positions of its last
    rebuild and rebuilds only when some robot has moved more than ``skin_m / 2`` since (or the
    number of robots changed). Until then every pair in range is in the list (two robots closed
    in by at most ``skin_m``), and the pairs beyond the range contribute exactly ``b = 1`` and
    ``c = 0``, so dropping them is exact; the list is in ``(i, j)`` order, so the arithmetic is
    that of :func:`potential_batch` operation for operation. It also keeps its scratch arrays,
    so a call allocates little more than its results.

    With ``groups`` it evaluates independent trials flattened into one array (as
    :func:`tugswarm.core.laws.grouped_potential` does): robots see only robots of their own group,
    and each group's rows equal ``potential_batch`` of that group alone, bit for bit.

    Not thread-safe (it is the simulation's own state). ``builds`` and ``calls`` count rebuilds
    and evaluations.

    Args:
        hull: the barge outline.
        params: field parameters.
        skin_m: Verlet skin (m), > 0; default a quarter of ``params.neighbour_range``. Larger
            skins rebuild less often but filter more candidate pairs at every call.

    Raises:
        ValueError: naming ``skin_m`` unless it is finite and > 0.
    """

    __slots__ = ("hull", "params", "skin_m", "builds", "calls", "_ref", "_groups", "_i", "_j",
                 "_limit2", "_work")

    def __init__(self, hull: Hull, params: FieldParams, skin_m: float | None = None) -> None:
        skin = 0.25 * params.neighbour_range if skin_m is None else float(skin_m)
        if not (np.isfinite(skin) and skin > 0.0):
            raise ValueError(f"skin_m: must be finite and > 0, got {skin_m!r}")
        self.hull, self.params, self.skin_m = hull, params, skin
        self.builds = self.calls = 0
        self._ref = np.zeros((0, 2))
        self._groups: np.ndarray | None = None
        self._i = self._j = np.zeros(0, dtype=np.int64)
        self._limit2 = 0.25 * skin * skin
        self._work = Scratch(keep=True)

    def __call__(self, positions: Any, groups: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """``(phi, grad)`` exactly as ``potential_batch(positions, hull, params)`` (per group).

        Args:
            positions: (N, 2) robot positions in the barge body frame (m), finite.
            groups: optional (N,) integer labels, one per independent trial; None = one swarm.

        Raises:
            ValueError: naming ``positions`` if not a finite (N, 2) array, ``groups`` if not
                (N,) integers.
        """
        p = check_positions(positions)
        x, y = xy_columns(p)
        if groups is not None:
            groups = np.asarray(groups)
            if groups.shape != (len(p),) or not np.issubdtype(groups.dtype, np.integer):
                raise ValueError(f"groups: must be (N,) = ({len(p)},) integers, got "
                                 f"{groups.dtype} {groups.shape}")
        if self.builds == 0 or self._regrouped(groups) or self._moved(x, y):
            cut = (self.params.neighbour_range + self.skin_m) * (1.0 + QUERY_SLACK)
            labels = None if groups is None else np.unique(groups, return_inverse=True)[1]
            self._i, self._j = candidate_pairs(x, y, cut, labels)
            self._ref = p.copy()
            self._groups = None if groups is None else groups.copy()
            self.builds += 1
        self.calls += 1
        w = self._work
        return _field(x, y, self.hull, self.params,
                      pairs_in_range(x, y, self._i, self._j, self.params, w), w)

    def _regrouped(self, groups: np.ndarray | None) -> bool:
        if groups is None or self._groups is None:
            return (groups is None) != (self._groups is None)
        return not np.array_equal(groups, self._groups)

    def _moved(self, x: np.ndarray, y: np.ndarray) -> bool:
        """True when the list may miss a pair: a new robot count or a move beyond skin / 2."""
        n = len(x)
        if len(self._ref) != n:
            return True
        w = self._work
        dx, dy = w("moved.dx", n), w("moved.dy", n)
        np.subtract(x, self._ref[:, 0], out=dx)
        np.subtract(y, self._ref[:, 1], out=dy)
        dx *= dx
        dy *= dy
        dx += dy
        return bool(dx.max(initial=0.0) > self._limit2)


def _field(x: np.ndarray, y: np.ndarray, hull: Hull, params: FieldParams, pairs: Pairs,
           work: Scratch) -> tuple[np.ndarray, np.ndarray]:
    # Divisions by zero happen only in lanes that are overwritten right after (sd = 0, dist = 0,
    # b = 0, rn = 0); the result is checked finite by the tests, not by warnings.
    with np.errstate(invalid="ignore", divide="ignore"):
        return _terms(x, y, hull, params, *pairs, work)


def _terms(x: np.ndarray, y: np.ndarray, hull: Hull, params: FieldParams, i: np.ndarray,
           j: np.ndarray, dx: np.ndarray, dy: np.ndarray, dist: np.ndarray, work: Scratch
           ) -> tuple[np.ndarray, np.ndarray]:
    n, m, keep = len(x), len(i), work.keeps
    rho, ds, ds2, scale = params.robot_radius, params.ds, params.ds2, params.b_scale

    def robots(name: str, dtype: Any = np.float64) -> np.ndarray:
        return work(name, n, dtype) if keep else np.empty(n, dtype)

    def pairs(name: str) -> np.ndarray:
        return work(name, m) if keep else np.empty(m)

    def accumulate(k: np.ndarray, v: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Sums of ``v`` over ``k``: ``np.bincount(k, v, n)``, or the same bits in ``out`` without
        allocating (``np.add.at`` from zero, in the same order; also for complex ``v``)."""
        if keep or v.dtype.kind == "c" or not k.size:  # (bincount of nothing is an int array)
            out.fill(0.0)
            np.add.at(out, k, v)
            return out
        return np.bincount(k, v, n)  # less call overhead on small swarms

    def signed(k: np.ndarray, l: np.ndarray, v: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``bincount(k, v) - bincount(l, v)``: s_ji = -s_ij. Complex ``v`` carries x and y in
        one pass (complex + and - are the two float ones, so the bits are the same)."""
        acc = accumulate(k, v, out)
        acc -= accumulate(l, v, robots("acc." + out.dtype.name, out.dtype))
        return acc

    # Workspace wall (obstacle 0): only robots within ds of it see it.
    rn, t = robots("rn"), robots("t")
    np.multiply(x, x, out=rn)
    np.multiply(y, y, out=t)
    rn += t
    np.sqrt(rn, out=rn)
    np.subtract(params.workspace_radius, rn, out=t)
    t -= rho
    wall = np.flatnonzero(t < ds)
    beta = robots("beta")
    beta.fill(1.0)
    w_b = w_db = w_sx = w_sy = np.zeros(0)
    if wall.size:
        w_b, w_db = obstacle_function(params.workspace_radius - rn[wall] - rho, ds)
        w_sx = np.where(rn[wall] > 0.0, -x[wall] / rn[wall], 0.0)
        w_sy = np.where(rn[wall] > 0.0, -y[wall] / rn[wall], 0.0)
        beta[wall] = w_b

    # The robot's own goal terms: d^2(r, O) (as a clearance) and g, from one projection.
    qx, qy, on_edge, index, tx, ty, sd = hull._project_arrays(
        x, y, (lambda name, dtype: work(name, n, dtype)) if keep else None)
    e, gamma, gx, gy = robots("e"), robots("gamma"), robots("gx"), robots("gy")
    np.subtract(sd, rho, out=e)
    np.multiply(e, e, out=gamma)
    np.divide(e, sd, out=t)
    t *= 2.0
    np.subtract(x, qx, out=gx)
    gx *= t
    np.subtract(y, qy, out=gy)
    gy *= t
    np.abs(sd, out=t)
    tiny = np.flatnonzero(t < SD_TINY)
    if tiny.size:  # on the outline: direction from the boundary normal, as in potential()
        nrm = hull._normals_at(x[tiny] - qx[tiny], y[tiny] - qy[tiny], on_edge[tiny],
                               index[tiny], sd[tiny])
        gx[tiny] = 2.0 * e[tiny] * nrm[:, 0]
        gy[tiny] = 2.0 * e[tiny] * nrm[:, 1]

    # Pairs: b, c and derivatives once per pair, scattered to both ends (s_ji = -s_ij).
    if rho:
        d = pairs("d")
        np.subtract(dist, 2.0 * rho, out=d)
    else:
        d = dist  # x - 0.0 == x
    sx, sy, u, den, b, ratio = (pairs(k) for k in ("sx", "sy", "u", "den", "b", "ratio"))
    np.divide(dx, dist, out=sx)
    np.divide(dy, dist, out=sy)
    np.multiply(d, d, out=u)
    u -= ds2
    np.multiply(u, u, out=den)  # u^2, then u^2 + 1
    np.multiply(den, scale, out=b)
    den += 1.0
    b /= den
    np.subtract(1.0, b, out=b)
    np.maximum(b, 0.0, out=b)
    np.multiply(d, scale * 4.0, out=ratio)  # db = -(scale 4 d u) / den^2, then db / b
    ratio *= u
    np.negative(ratio, out=ratio)
    den *= den
    ratio /= den
    ratio /= b
    if m and d.min() <= 0.0:  # contact or overlap: b = 0, no slope; coincident: no direction
        bad = np.flatnonzero(d <= 0.0)
        b[bad] = ratio[bad] = 0.0
        still = bad[dist[bad] == 0.0]
        sx[still] = sy[still] = 0.0
    if m and b.min() == 0.0:
        ratio[b == 0.0] = 0.0

    near = np.flatnonzero(d <= params.dmin)  # c_ij: usually a small subset of the pairs
    if near.size:
        ic, jc = i[near], j[near]
        tc = params.dmin - d[near]
        c = params.nu * (tc * tc * tc)
        dc = -3.0 * params.nu * (tc * tc)
        acc2 = accumulate(ic, c, robots("acc2"))
        acc2 += accumulate(jc, c, robots("acc"))
        gamma += acc2
        vc = np.empty(near.size, dtype=np.complex128)
        np.multiply(dc, sx[near], out=vc.real)
        np.multiply(dc, sy[near], out=vc.imag)
        sc = signed(ic, jc, vc, robots("rc", np.complex128))
        gx += sc.real
        gy += sc.imag

    rq, gm = robots("rq"), robots("gm")
    np.multiply(qx, qx, out=rq)
    np.multiply(qy, qy, out=t)
    rq += t
    np.sqrt(rq, out=rq)
    np.subtract(hull.r_max, rq, out=gm)
    np.multiply(gm, gm, out=t)
    gamma += t
    np.multiply(tx, qx, out=t)  # w = (-2 gm (t . q) / |q|) on edges, 0 at vertices
    np.multiply(ty, qy, out=e)
    t += e
    gm *= -2.0
    t *= gm
    t /= rq
    t *= on_edge
    np.multiply(t, tx, out=e)
    gx += e
    np.multiply(t, ty, out=e)
    gy += e

    np.multiply.at(beta, i, b)
    np.multiply.at(beta, j, b)
    vc = work("vc", m, np.complex128)
    np.multiply(ratio, sx, out=vc.real)
    np.multiply(ratio, sy, out=vc.imag)
    rc = signed(i, j, vc, robots("rc", np.complex128))
    rx, ry = rc.real, rc.imag
    if wall.size:
        w_ratio = np.where(w_b > 0.0, w_db / w_b, 0.0)
        rx[wall] += w_ratio * w_sx
        ry[wall] += w_ratio * w_sy

    bk, damp = robots("bk"), robots("damp")
    np.power(beta, 1.0 / params.kappa, out=bk)
    np.negative(bk, out=damp)
    np.exp(damp, out=damp)
    phi = gamma * damp
    np.divide(gamma, params.kappa, out=t)  # rep = gamma / kappa * beta^(1/kappa)
    t *= bk
    grad = np.empty((n, 2))
    rx *= t
    np.subtract(gx, rx, out=rx)
    np.multiply(damp, rx, out=grad[:, 0])
    ry *= t
    np.subtract(gy, ry, out=ry)
    np.multiply(damp, ry, out=grad[:, 1])

    if beta.min(initial=1.0) < BETA_COLLISION:  # escape fallback, as in potential()
        hit = np.flatnonzero(beta < BETA_COLLISION)
        wp = 1.0 - b
        ex = signed(i, j, wp * sx, np.empty(n))
        ey = signed(i, j, wp * sy, np.empty(n))
        if wall.size:
            ex[wall] += (1.0 - w_b) * w_sx
            ey[wall] += (1.0 - w_b) * w_sy
        ex, ey, ggx, ggy = ex[hit], ey[hit], gx[hit], gy[hit]
        norm = np.sqrt(ex * ex + ey * ey)
        mag = np.sqrt(ggx * ggx + ggy * ggy) + gamma[hit] / ds
        free = norm > 0.0
        grad[hit, 0] = np.where(free, -mag * (ex / norm), ggx)
        grad[hit, 1] = np.where(free, -mag * (ey / norm), ggy)
    return phi, grad
