"""The field for all robots at once: what simulations and studies call.

Same functions as :func:`tugswarm.core.field.potential` (see that module for the definitions and
the inside-hull / collision-state behaviour), evaluated for N robots in O(N log N): a
``scipy.spatial.cKDTree`` finds the pairs within ``neighbour_range`` and every pair quantity is a
numpy array over pairs, accumulated per robot with ``np.bincount`` (sums) and ``np.multiply.at``
(products).

Algebra differs from the one-robot path in one place: the repulsion uses
``beta^(1/kappa - 1) grad beta = beta^(1/kappa) sum_j (b'_j / b_j) grad d_j`` (exact for
``beta > 0``; only non-collision robots use it), which avoids the per-robot product over "all
obstacles but j". The results agree with :func:`potential` to rounding (tests: 1e-12).

Determinism: pairs are sorted by ``(i, j)`` and per-pair arithmetic is elementwise (+ - * / sqrt),
so robot ``i``'s result depends bit for bit on its own neighbours only, never on where the other
robots are or how the tree happened to order them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from tugswarm.core.field_params import FieldParams
from tugswarm.core.field_terms import BETA_COLLISION, SD_TINY, obstacle_function
from tugswarm.core.geometry import Hull

__all__ = ["neighbour_pairs", "potential_batch"]

# The tree compares distances its own way; query slightly wider and filter on our own arithmetic,
# so the pair set is exactly {clearance < ds} as in the one-robot path.
_QUERY_SLACK = 1e-9


def _positions(positions: Any) -> np.ndarray:
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"positions: must have shape (N, 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("positions: must be finite (found NaN or inf)")
    return p


def neighbour_pairs(
    positions: Any, params: FieldParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pairs of robots within range of each other's field, in canonical order.

    Returns:
        ``(i, j, dx, dy, dist)``: int64 arrays ``i < j`` sorted by ``(i, j)``, with
        ``dx, dy = r_i - r_j`` and ``dist = |r_i - r_j|``, for every pair whose clearance
        ``dist - 2 rho`` is below ``ds`` (i.e. centre distance below ``params.neighbour_range``).

    Raises:
        ValueError: naming ``positions`` if not a finite (N, 2) array.
    """
    p = _positions(positions)
    return _pairs(p, np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]), params)


def _pairs(
    p: np.ndarray, x: np.ndarray, y: np.ndarray, params: FieldParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    n = len(p)
    if n < 2:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0), np.zeros(0), np.zeros(0)
    # Unbalanced, non-compact trees build ~2x faster and query as fast on swarm-like clouds.
    tree = cKDTree(p, balanced_tree=False, compact_nodes=False)
    raw = tree.query_pairs(params.neighbour_range * (1.0 + _QUERY_SLACK), output_type="ndarray")
    key = np.sort(raw[:, 0].astype(np.int64) * n + raw[:, 1])
    i = key // n
    j = key - i * n
    dx = x[i] - x[j]
    dy = y[i] - y[j]
    dist = np.sqrt(dx * dx + dy * dy)
    keep = dist - 2.0 * params.robot_radius < params.ds
    if not np.all(keep):
        i, j, dx, dy, dist = i[keep], j[keep], dx[keep], dy[keep], dist[keep]
    return i, j, dx, dy, dist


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
    p = _positions(positions)
    # Divisions by zero happen only in lanes that are overwritten right after (sd = 0, dist = 0,
    # b = 0, rn = 0); the result is checked finite by the tests, not by warnings.
    with np.errstate(invalid="ignore", divide="ignore"):
        return _batch(p, hull, params)


def _batch(p: np.ndarray, hull: Hull, params: FieldParams) -> tuple[np.ndarray, np.ndarray]:
    n = len(p)
    rho, ds, ds2, scale = params.robot_radius, params.ds, params.ds2, params.b_scale
    x = np.ascontiguousarray(p[:, 0])
    y = np.ascontiguousarray(p[:, 1])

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
    coef = 2.0 * (e / sd)
    gx = coef * (x - qx)
    gy = coef * (y - qy)
    tiny = np.flatnonzero(np.abs(sd) < SD_TINY)
    if tiny.size:  # on the outline: direction from the boundary normal, as in potential()
        nrm = hull._normals_at(x[tiny] - qx[tiny], y[tiny] - qy[tiny], on_edge[tiny],
                               index[tiny], sd[tiny])
        gx[tiny] = 2.0 * e[tiny] * nrm[:, 0]
        gy[tiny] = 2.0 * e[tiny] * nrm[:, 1]

    # Pairs: b, c and derivatives once per pair, scattered to both ends (s_ji = -s_ij).
    i, j, dx, dy, dist = _pairs(p, x, y, params)
    d = dist - 2.0 * rho
    sx = dx / dist
    sy = dy / dist
    u = d * d - ds2
    u2 = u * u
    den = u2 + 1.0
    b = np.maximum(1.0 - scale * u2 / den, 0.0)
    db = -(scale * 4.0 * d * u) / (den * den)
    ratio = db / b
    bad = np.flatnonzero(d <= 0.0)
    if bad.size:  # contact or overlap: b = 0, no slope; coincident robots have no direction
        b[bad] = db[bad] = ratio[bad] = 0.0
        still = bad[dist[bad] == 0.0]
        sx[still] = sy[still] = 0.0
    ratio[b == 0.0] = 0.0

    def signed(k: np.ndarray, m: np.ndarray, w: np.ndarray) -> np.ndarray:
        if not k.size:  # bincount of nothing is an int array
            return np.zeros(n)
        return np.bincount(k, w, n) - np.bincount(m, w, n)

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
    w = (-2.0 * gm * (tx * qx + ty * qy) / rq) * on_edge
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
    grad[:, 0] = damp * (gx - rep * rx)
    grad[:, 1] = damp * (gy - rep * ry)

    hit = np.flatnonzero(beta < BETA_COLLISION)
    if hit.size:  # escape fallback, as in potential()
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
