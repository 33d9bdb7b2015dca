"""The pieces of the field (NOTES.md), vectorised with numpy: b, c_ij, d^2(r, O), g.

Each returns the value and its derivative, so tests can check them one by one and the batch path
(:mod:`tugswarm.core.field_batch`) can assemble them. The one-robot path in
:mod:`tugswarm.core.field` uses plain-Python transcriptions of the same arithmetic (same operations
in the same order), so both agree to rounding.

Distances here are clearances (see :class:`~tugswarm.core.field_params.FieldParams`): for the
paper's point robots (``robot_radius = 0``) they are the paper's distances.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tugswarm.core.geometry import BoundaryProjection, Hull

__all__ = [
    "BETA_COLLISION",
    "SD_TINY",
    "distance_term_from",
    "grasp_quality",
    "grasp_term_from",
    "hull_distance_term",
    "obstacle_function",
    "pair_cost",
]

BETA_COLLISION = 1e-300
"""``beta_i`` below this is a collision state (some clearance <= 0, or so close to 0 that
``beta^(1/kappa - 1)`` would overflow): the gradient switches to the documented escape fallback."""

SD_TINY = 1e-100
"""Below this |signed distance| (m) the hull term's gradient direction is taken from the boundary
normal instead of ``(r - rbar) / sd``, whose ratio of two tiny numbers would lose its precision."""


def obstacle_function(d: Any, ds: float) -> tuple[np.ndarray, np.ndarray]:
    """The paper's pair obstacle function ``b(d)`` (eqs. 2, 3) and ``db/dd``, elementwise.

    ``b(d) = 1 - ((1 + ds^4) / ds^4) (d^2 - ds^2)^2 / ((d^2 - ds^2)^2 + 1)`` for ``0 < d < ds``,
    ``b = 1`` (``db = 0``) for ``d >= ds``. ``b(0) = 0`` and ``b`` is C1 at ``ds``. For ``d <= 0``
    (contact, overlap of disc robots, a robot outside the workspace) ``b = 0`` and ``db = 0``: the
    paper's formula is even in ``d`` and would rise again for negative clearances. The result is
    also clamped at 0 from below, against rounding just above ``d = 0``.
    """
    d = np.asarray(d, dtype=float)
    ds2 = ds * ds
    ds4 = ds**4
    scale = (1.0 + ds4) / ds4
    u = d * d - ds2
    u2 = u * u
    den = u2 + 1.0
    b = np.maximum(1.0 - scale * u2 / den, 0.0)
    db = -(scale * 4.0 * d * u) / (den * den)
    inside = (d > 0.0) & (d < ds)
    b = np.where(inside, b, np.where(d >= ds, 1.0, 0.0))
    db = np.where(inside, db, 0.0)
    return b, db


def pair_cost(d: Any, dmin: float, nu: float) -> tuple[np.ndarray, np.ndarray]:
    """``c(d) = nu (dmin - d)^3`` for ``d <= dmin``, else 0 (eq. 5), and ``dc/dd``, elementwise.

    ``c`` is C2 at ``dmin``. Defined for every ``d`` (negative clearances included: overlapping
    discs cost more, monotonically).
    """
    d = np.asarray(d, dtype=float)
    t = dmin - d
    active = d <= dmin
    c = np.where(active, nu * t**3, 0.0)
    dc = np.where(active, -3.0 * nu * (t * t), 0.0)
    return c, dc


def hull_distance_term(
    positions: Any, hull: Hull, robot_radius: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """The ``d^2(r_i, O)`` term of ``gamma`` and its gradient, for (N, 2) or (2,) positions.

    The value is ``e^2`` with ``e = sd(r) - rho`` the disc's clearance to the barge (``sd`` the
    signed distance to the outline). Outside the hull and for ``rho = 0`` this is exactly the
    paper's ``d^2(r, O) = |r - rbar|^2`` with gradient ``2 (r - rbar)``. Inside the hull (outside
    the paper's domain ``W - O``) it deliberately departs from "``d = 0`` inside ``O``": the value
    is the squared distance to the boundary and its gradient ``2 e grad sd`` points inward, so
    ``-k grad`` pushes a robot that estimation noise put inside back out along the outward normal
    to contact, instead of leaving it to drift along the grasp term through the hull. Value and
    gradient are continuous across the boundary (both vanish at contact).
    """
    p = np.asarray(positions, dtype=float)
    pts = p.reshape(-1, 2)
    value, grad = distance_term_from(pts, hull.closest_boundary_points(pts), robot_radius)
    if p.ndim == 1:
        return value[0], grad[0]
    return value, grad


def distance_term_from(
    pts: np.ndarray, proj: BoundaryProjection, robot_radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`hull_distance_term` from an existing projection of (N, 2) points (batch reuse)."""
    sd = proj.signed_distance
    e = sd - robot_radius
    value = e * e
    big = np.abs(sd) >= SD_TINY
    diff = pts - proj.point
    with np.errstate(invalid="ignore", divide="ignore"):  # the other branch covers sd ~ 0
        coef = 2.0 * (e / sd)
        grad = np.where(big[:, None], coef[:, None] * diff, (2.0 * e)[:, None] * proj.normal)
    return value, grad


def grasp_quality(positions: Any, hull: Hull) -> tuple[np.ndarray, np.ndarray]:
    """The modified max-transfer term ``g_i = (r_max - |rbar_i|)^2`` (eq. 9) and its gradient.

    On an edge (unit tangent ``t``), ``d rbar / d r = t t^T`` gives
    ``grad g = -2 (r_max - |rbar|) t (t . rbar) / |rbar|``, tangential; at a vertex ``grad g = 0``
    (NOTES.md). ``0 <= g < r_max^2`` (``|rbar| > 0`` because the origin is strictly inside), and
    ``g = 0`` exactly at the vertices of radius ``r_max``. Note ``g`` is continuous but not C1
    across the boundary of a vertex's normal cone unless that vertex has radius ``r_max``.
    (2,) -> (float, (2,)); (N, 2) -> ((N,), (N, 2)).
    """
    p = np.asarray(positions, dtype=float)
    g, grad = grasp_term_from(hull.closest_boundary_points(p.reshape(-1, 2)), hull.r_max)
    if p.ndim == 1:
        return g[0], grad[0]
    return g, grad


def grasp_term_from(proj: BoundaryProjection, r_max: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`grasp_quality` from an existing projection (batch reuse)."""
    q = proj.point
    t = proj.tangent
    rq = np.sqrt(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1])
    gm = r_max - rq
    g = gm * gm
    w = -2.0 * gm * (t[:, 0] * q[:, 0] + t[:, 1] * q[:, 1]) / rq
    grad = np.where(proj.on_edge[:, None], w[:, None] * t, 0.0)
    return g, grad
