"""The field for all robots at once: what simulations and studies call.

Same functions as :func:`tugswarm.core.field.potential` (see that module for the definitions and
the inside-hull / collision-state behaviour), evaluated for N robots in O(N): a cell list finds
the pairs within ``neighbour_range`` and every pair quantity is a numpy array over pairs,
accumulated per robot with ``np.bincount`` (sums) and ``np.multiply.at`` (products).
:class:`BatchField` adds a Verlet neighbour list for simulations, which call the field at every
step on positions that barely moved.

Algebra differs from the one-robot path in one place: the repulsion uses
``beta^(1/kappa - 1) grad beta = beta^(1/kappa) sum_j (b'_j / b_j) grad d_j`` (exact for
``beta > 0``; only non-collision robots use it), which avoids the per-robot product over "all
obstacles but j". The results agree with :func:`potential` to rounding (tests: 1e-12).

Determinism: pairs are sorted by ``(i, j)`` and per-pair arithmetic is elementwise (+ - * / sqrt),
so robot ``i``'s result depends bit for bit on its own neighbours only, never on where the other
robots are, on how the search happened to find the pairs, or on whether a Verlet list was used.

Neighbour search: robots are sorted into square cells of side ``cut / 2`` by a radix sort of the
cell ids; a pair closer than ``cut`` is then at most two cells apart in x and in y. For a robot in
cell ``(cx, cy)`` the candidates with a higher sorted position are three contiguous runs of the
sorted array: later robots of its own row up to ``cx + 2``, and cells ``cx - 2 .. cx + 2`` of the
next two rows. The runs are expanded with ``np.repeat`` and filtered on the squared distance,
about 2 candidates per pair on a uniform swarm. A grid with far more cells than robots (a sparse
swarm spread over a huge area) falls back to ``scipy.spatial.cKDTree``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from tugswarm.core.field_params import FieldParams
from tugswarm.core.field_terms import BETA_COLLISION, SD_TINY, obstacle_function
from tugswarm.core.geometry import Hull

__all__ = ["BatchField", "neighbour_pairs", "potential_batch"]

# Searches use a cut-off slightly wider than the range and the exact filter is our own arithmetic,
# so the pair set is exactly {clearance < ds} as in the one-robot path.
_QUERY_SLACK = 1e-9
# Cell grids larger than this (cells per robot, plus a constant) use the KD-tree instead: the
# grid's per-cell arrays would cost more than the tree.
_CELLS_PER_ROBOT = 16
_CELLS_FLOOR = 1 << 16
# Up to this many robots every pair is a candidate (at most 2016 pairs: cheaper than any search).
_ALL_PAIRS_UP_TO = 64

_Pairs = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _positions(positions: Any) -> np.ndarray:
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"positions: must have shape (N, 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("positions: must be finite (found NaN or inf)")
    return p


def _columns(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1])


# ------------------------------------------------------------------------- neighbour search
def _candidates(x: np.ndarray, y: np.ndarray, cut: float) -> tuple[np.ndarray, np.ndarray]:
    """``(i, j)`` int64, ``i < j`` sorted by ``(i, j)``: every pair closer than ``cut`` (and
    possibly pairs at ``cut`` to rounding; callers filter on their own arithmetic)."""
    n = len(x)
    if n <= _ALL_PAIRS_UP_TO:  # already in canonical order; fewer numpy calls than a search
        i, j = np.triu_indices(n, 1)
        return i.astype(np.int64), j.astype(np.int64)
    found = _grid_candidates(x, y, cut)
    if found is None:
        tree = cKDTree(np.column_stack((x, y)), balanced_tree=False, compact_nodes=False)
        raw = tree.query_pairs(cut, output_type="ndarray")
        ia, ib = raw[:, 0].astype(np.int64), raw[:, 1].astype(np.int64)  # ia < ib already
    else:
        ia, ib = found
    # canonical order: sort (i << 32 | j), i = min, j = max (n < 2**31)
    key = np.minimum(ia, ib)
    key <<= 32
    np.maximum(ia, ib, out=ia)
    key |= ia
    key.sort()
    i = key >> 32
    key &= 0xFFFFFFFF
    return i, key


def _grid_candidates(
    x: np.ndarray, y: np.ndarray, cut: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """Unordered ``(a, b)`` original indices of the pairs with squared distance < cut^2, by the
    cell list of the module docstring; None when the grid would be too large."""
    n = len(x)
    inv = 2.0 / cut
    fx = x - x.min()
    fx *= inv
    np.floor(fx, out=fx)
    fy = y - y.min()
    fy *= inv
    np.floor(fy, out=fy)
    w = float(fx.max()) + 5.0  # two empty columns on either side: runs never wrap into a row
    h = float(fy.max()) + 3.0  # two empty rows on top
    ncell = w * h
    if ncell > _CELLS_PER_ROBOT * n + _CELLS_FLOOR:
        return None
    w_i = int(w)
    fy *= w
    fy += fx
    fy += 2.0
    cid = fy.astype(np.intp)
    order = _argsort_cells(cid, int(ncell))
    sid = cid[order]
    counts = np.bincount(cid, minlength=int(ncell))
    end = np.cumsum(counts)
    start = end - counts
    # runs [lo, lo + ln) of sorted positions: own row (later robots, up to cx + 2), next two rows
    lo = np.empty((n, 3), dtype=np.intp)
    ln = np.empty((n, 3), dtype=np.intp)
    lo[:, 0] = np.arange(1, n + 1)
    np.take(end, sid + 2, out=ln[:, 0])
    sid += w_i - 2
    np.take(start, sid, out=lo[:, 1])
    np.take(end, sid + 4, out=ln[:, 1])
    sid += w_i
    np.take(start, sid, out=lo[:, 2])
    np.take(end, sid + 4, out=ln[:, 2])
    ln -= lo
    flat = ln.ravel()
    first = np.cumsum(flat)
    first -= flat
    b = np.repeat(lo.ravel() - first, flat)
    b += np.arange(len(b))
    a = np.repeat(np.arange(n), ln.sum(axis=1))
    xs = x[order]
    ys = y[order]
    dx = xs[a]
    dx -= xs[b]
    dy = ys[a]
    dy -= ys[b]
    dx *= dx
    dy *= dy
    dx += dy
    keep = np.flatnonzero(dx < cut * cut)
    return order[a[keep]], order[b[keep]]


def _argsort_cells(cid: np.ndarray, ncell: int) -> np.ndarray:
    """Argsort of non-negative cell ids below ``ncell`` (< 2**32): numpy's radix sort (16-bit keys),
    in two stable passes above 2**16 cells. Order within a cell is irrelevant to the search."""
    if ncell <= 1 << 16:
        return np.argsort(cid.astype(np.uint16), kind="stable")
    low = np.argsort((cid & 0xFFFF).astype(np.uint16), kind="stable")
    return low[np.argsort((cid[low] >> 16).astype(np.uint16), kind="stable")]


def _in_range(x: np.ndarray, y: np.ndarray, i: np.ndarray, j: np.ndarray, p: FieldParams) -> _Pairs:
    """The candidate pairs whose clearance ``|r_i - r_j| - 2 rho`` is below ``ds``, with
    ``dx, dy = r_i - r_j`` and ``dist``; order kept."""
    dx = x[i]
    dx -= x[j]
    dy = y[i]
    dy -= y[j]
    dist = dx * dx
    dist += dy * dy
    np.sqrt(dist, out=dist)
    keep = dist - 2.0 * p.robot_radius < p.ds
    if not np.all(keep):
        k = np.flatnonzero(keep)
        i, j, dx, dy, dist = i[k], j[k], dx[k], dy[k], dist[k]
    return i, j, dx, dy, dist


def neighbour_pairs(positions: Any, params: FieldParams) -> _Pairs:
    """Pairs of robots within range of each other's field, in canonical order.

    Returns:
        ``(i, j, dx, dy, dist)``: int64 arrays ``i < j`` sorted by ``(i, j)``, with
        ``dx, dy = r_i - r_j`` and ``dist = |r_i - r_j|``, for every pair whose clearance
        ``dist - 2 rho`` is below ``ds`` (i.e. centre distance below ``params.neighbour_range``).

    Raises:
        ValueError: naming ``positions`` if not a finite (N, 2) array.
    """
    x, y = _columns(_positions(positions))
    i, j = _candidates(x, y, params.neighbour_range * (1.0 + _QUERY_SLACK))
    return _in_range(x, y, i, j, params)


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
    x, y = _columns(_positions(positions))
    i, j = _candidates(x, y, params.neighbour_range * (1.0 + _QUERY_SLACK))
    return _field(x, y, hull, params, _in_range(x, y, i, j, params))


class BatchField:
    """:func:`potential_batch` for a simulation: same results, bit for bit, with a Verlet list.

    It keeps the candidate pairs within ``neighbour_range + skin_m`` of the positions of its last
    rebuild and rebuilds only when some robot has moved more than ``skin_m / 2`` since (or the
    number of robots changed). Until then every pair in range is in the list (two robots closed
    in by at most ``skin_m``), and the pairs beyond the range contribute exactly ``b = 1`` and
    ``c = 0``, so dropping them is exact; the list is in ``(i, j)`` order, so the arithmetic is
    that of :func:`potential_batch` operation for operation.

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

    __slots__ = ("hull", "params", "skin_m", "builds", "calls", "_ref", "_i", "_j", "_limit2")

    def __init__(self, hull: Hull, params: FieldParams, skin_m: float | None = None) -> None:
        skin = 0.25 * params.neighbour_range if skin_m is None else float(skin_m)
        if not (np.isfinite(skin) and skin > 0.0):
            raise ValueError(f"skin_m: must be finite and > 0, got {skin_m!r}")
        self.hull, self.params, self.skin_m = hull, params, skin
        self.builds = self.calls = 0
        self._ref: tuple[np.ndarray, np.ndarray] | None = None
        self._i = self._j = np.zeros(0, dtype=np.int64)
        self._limit2 = 0.25 * skin * skin

    def __call__(self, positions: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(phi, grad)`` exactly as ``potential_batch(positions, hull, params)``.

        Raises:
            ValueError: naming ``positions`` if not a finite (N, 2) array.
        """
        x, y = _columns(_positions(positions))
        if self._stale(x, y):
            cut = (self.params.neighbour_range + self.skin_m) * (1.0 + _QUERY_SLACK)
            self._i, self._j = _candidates(x, y, cut)
            self._ref = (x.copy(), y.copy())
            self.builds += 1
        self.calls += 1
        return _field(x, y, self.hull, self.params, _in_range(x, y, self._i, self._j, self.params))

    def _stale(self, x: np.ndarray, y: np.ndarray) -> bool:
        if self._ref is None or len(self._ref[0]) != len(x):
            return True
        dx = x - self._ref[0]
        dy = y - self._ref[1]
        dx *= dx
        dy *= dy
        dx += dy
        return bool(dx.max(initial=0.0) > self._limit2)


def _field(x: np.ndarray, y: np.ndarray, hull: Hull, params: FieldParams, pairs: _Pairs
           ) -> tuple[np.ndarray, np.ndarray]:
    # Divisions by zero happen only in lanes that are overwritten right after (sd = 0, dist = 0,
    # b = 0, rn = 0); the result is checked finite by the tests, not by warnings.
    with np.errstate(invalid="ignore", divide="ignore"):
        return _terms(x, y, hull, params, *pairs)


def _terms(x: np.ndarray, y: np.ndarray, hull: Hull, params: FieldParams, i: np.ndarray,
           j: np.ndarray, dx: np.ndarray, dy: np.ndarray, dist: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    n = len(x)
    rho, ds, ds2, scale = params.robot_radius, params.ds, params.ds2, params.b_scale

    # Workspace wall (obstacle 0): only robots within ds of it see it.
    rn = np.sqrt(x * x + y * y)
    wall = np.flatnonzero(params.workspace_radius - rn - rho < ds)
    b0 = np.ones(n)
    w_b = w_db = w_sx = w_sy = np.zeros(0)
    if wall.size:
        w_b, w_db = obstacle_function(params.workspace_radius - rn[wall] - rho, ds)
        w_sx = np.where(rn[wall] > 0.0, -x[wall] / rn[wall], 0.0)
        w_sy = np.where(rn[wall] > 0.0, -y[wall] / rn[wall], 0.0)
        b0[wall] = w_b

    # The robot's own goal terms: d^2(r, O) (as a clearance) and g, from one projection.
    qx, qy, on_edge, index, tx, ty, sd = hull._project_arrays(x, y)
    e = sd - rho
    gamma = e * e
    coef = e / sd
    coef *= 2.0
    gx = x - qx
    gx *= coef
    gy = y - qy
    gy *= coef
    tiny = np.flatnonzero(np.abs(sd) < SD_TINY)
    if tiny.size:  # on the outline: direction from the boundary normal, as in potential()
        nrm = hull._normals_at(x[tiny] - qx[tiny], y[tiny] - qy[tiny], on_edge[tiny],
                               index[tiny], sd[tiny])
        gx[tiny] = 2.0 * e[tiny] * nrm[:, 0]
        gy[tiny] = 2.0 * e[tiny] * nrm[:, 1]

    # Pairs: b, c and derivatives once per pair, scattered to both ends (s_ji = -s_ij).
    d = dist - 2.0 * rho if rho else dist  # x - 0.0 == x
    sx = dx / dist
    sy = dy / dist
    u = d * d
    u -= ds2
    den = u * u  # u^2, then u^2 + 1
    b = den * scale
    den += 1.0
    b /= den
    np.subtract(1.0, b, out=b)
    np.maximum(b, 0.0, out=b)
    db = d * (scale * 4.0)
    db *= u
    np.negative(db, out=db)
    den *= den
    db /= den
    ratio = db / b
    if d.size and d.min() <= 0.0:  # contact or overlap: b = 0, no slope; coincident: no direction
        bad = np.flatnonzero(d <= 0.0)
        b[bad] = db[bad] = ratio[bad] = 0.0
        still = bad[dist[bad] == 0.0]
        sx[still] = sy[still] = 0.0
    if b.size and b.min() == 0.0:
        ratio[b == 0.0] = 0.0

    def signed(k: np.ndarray, m: np.ndarray, w: np.ndarray) -> np.ndarray:
        if not k.size:  # bincount of nothing is an int array
            return np.zeros(n)
        out = np.bincount(k, w, n)
        out -= np.bincount(m, w, n)
        return out

    near = np.flatnonzero(d <= params.dmin)  # c_ij: usually a small subset of the pairs
    if near.size:
        ic, jc = i[near], j[near]
        t = params.dmin - d[near]
        c = params.nu * (t * t * t)
        dc = -3.0 * params.nu * (t * t)
        gamma += np.bincount(ic, c, n) + np.bincount(jc, c, n)
        gx += signed(ic, jc, dc * sx[near])
        gy += signed(ic, jc, dc * sy[near])

    rq = np.sqrt(qx * qx + qy * qy)
    gm = hull.r_max - rq
    gamma += gm * gm
    w = tx * qx
    w += ty * qy
    w *= -2.0 * gm
    w /= rq
    w *= on_edge
    gx += w * tx
    gy += w * ty

    beta = b0
    np.multiply.at(beta, i, b)
    np.multiply.at(beta, j, b)
    rx = signed(i, j, ratio * sx)
    ry = signed(i, j, ratio * sy)
    if wall.size:
        w_ratio = np.where(w_b > 0.0, w_db / w_b, 0.0)
        rx[wall] += w_ratio * w_sx
        ry[wall] += w_ratio * w_sy

    bk = beta ** (1.0 / params.kappa)
    damp = np.exp(-bk)
    phi = gamma * damp
    rep = gamma / params.kappa * bk
    grad = np.empty((n, 2))
    rx *= rep
    np.subtract(gx, rx, out=rx)
    np.multiply(damp, rx, out=grad[:, 0])
    ry *= rep
    np.subtract(gy, ry, out=ry)
    np.multiply(damp, ry, out=grad[:, 1])

    if beta.min(initial=1.0) < BETA_COLLISION:  # escape fallback, as in potential()
        hit = np.flatnonzero(beta < BETA_COLLISION)
        wp = 1.0 - b
        ex = signed(i, j, wp * sx)
        ey = signed(i, j, wp * sy)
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
