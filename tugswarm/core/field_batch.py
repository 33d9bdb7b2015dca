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
from tugswarm.core.field_terms import (
    BETA_COLLISION,
    distance_term_from,
    grasp_term_from,
    obstacle_function,
    pair_cost,
)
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
    n = len(p)
    if n < 2:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0), np.zeros(0), np.zeros(0)
    tree = cKDTree(p, balanced_tree=False, compact_nodes=False)
    raw = tree.query_pairs(params.neighbour_range * (1.0 + _QUERY_SLACK), output_type="ndarray")
    key = np.sort(raw[:, 0].astype(np.int64) * n + raw[:, 1])
    i = key // n
    j = key - i * n
    dx = p[i, 0] - p[j, 0]
    dy = p[i, 1] - p[j, 1]
    dist = np.sqrt(dx * dx + dy * dy)
    keep = dist - 2.0 * params.robot_radius < params.ds
    return i[keep], j[keep], dx[keep], dy[keep], dist[keep]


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
    n = len(p)
    rho, ds = params.robot_radius, params.ds
    x, y = p[:, 0], p[:, 1]

    # Workspace wall: obstacle 0.
    rn = np.sqrt(x * x + y * y)
    b0, db0 = obstacle_function(params.workspace_radius - rn - rho, ds)
    with np.errstate(invalid="ignore", divide="ignore"):
        s0 = np.where((rn > 0.0)[:, None], -p / rn[:, None], 0.0)
        ratio0 = np.where(b0 > 0.0, db0 / b0, 0.0)

    # Goal terms of the robot itself: d^2(r, O) and g, from one projection.
    proj = hull.closest_boundary_points(p)
    h, grad_h = distance_term_from(p, proj, rho)
    g, grad_g = grasp_term_from(proj, hull.r_max)

    # Pairs: b, c and their derivatives once per pair, scattered to both ends (s_ji = -s_ij).
    i, j, dx, dy, dist = neighbour_pairs(p, params)
    d = dist - 2.0 * rho
    with np.errstate(invalid="ignore", divide="ignore"):
        sx = np.where(dist > 0.0, dx / dist, 0.0)
        sy = np.where(dist > 0.0, dy / dist, 0.0)
    b, db = obstacle_function(d, ds)
    c, dc = pair_cost(d, params.dmin, params.nu)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(b > 0.0, db / b, 0.0)

    def both(w: np.ndarray) -> np.ndarray:  # sum of a symmetric pair quantity per robot
        return np.bincount(i, w, n) + np.bincount(j, w, n)

    def signed(w: np.ndarray) -> np.ndarray:  # sum of w * s per robot, s flipping for j
        return np.bincount(i, w, n) - np.bincount(j, w, n)

    beta = b0.copy()
    np.multiply.at(beta, i, b)
    np.multiply.at(beta, j, b)

    gamma = h + both(c) + g
    grad_gamma = grad_h + np.column_stack((signed(dc * sx), signed(dc * sy))) + grad_g
    rsum = ratio0[:, None] * s0 + np.column_stack((signed(ratio * sx), signed(ratio * sy)))

    bk = beta ** (1.0 / params.kappa)
    damp = np.exp(-bk)
    phi = gamma * damp
    rep = gamma / params.kappa * bk
    grad = damp[:, None] * (grad_gamma - rep[:, None] * rsum)

    hit = beta < BETA_COLLISION
    if np.any(hit):  # escape fallback, as in potential()
        w0 = 1.0 - b0
        wp = 1.0 - b
        esc = w0[:, None] * s0 + np.column_stack((signed(wp * sx), signed(wp * sy)))
        norm = np.sqrt(esc[:, 0] * esc[:, 0] + esc[:, 1] * esc[:, 1])
        gg = np.sqrt(grad_gamma[:, 0] ** 2 + grad_gamma[:, 1] ** 2)
        mag = gg + gamma / ds
        with np.errstate(invalid="ignore", divide="ignore"):
            escape = np.where((norm > 0.0)[:, None], -mag[:, None] * (esc / norm[:, None]),
                              grad_gamma)
        grad = np.where(hit[:, None], escape, grad)
    return phi, grad
