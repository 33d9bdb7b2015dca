"""The paper's potential field for one robot, exactly as NOTES.md states it, in plain Python.

For robot ``i`` at ``r`` (barge body frame) with neighbours ``r_j``:

* obstacles: the workspace wall (clearance ``d_0 = R - |r| - rho``) and every neighbour with
  clearance ``d_j = |r - r_j| - 2 rho < ds`` (the sensing model; farther ones have ``b = 1``);
* ``beta_i = b(d_0) prod_j b(d_j)`` (eq. 1) with ``b`` of eqs. (2, 3);
* local ``gamma_i = d^2(r, O) + sum_j c_ij + (r_max - |rbar|)^2`` (eqs. 4, 5, 9; NOTES.md's
  decentralised reading), ``c_ij = nu (dmin - d_j)^3`` for ``d_j <= dmin``;
* ``phi_i = gamma_i exp(-beta_i^(1/kappa))`` (eq. 10) and, by eq. (16),
  ``grad phi_i = exp(-beta_i^(1/kappa)) (grad gamma_i - (gamma_i / kappa) beta_i^(1/kappa - 1)
  grad beta_i)`` with ``grad beta_i = sum_j b'(d_j) (prod_{k != j} b(d_k)) grad d_j``.

With ``robot_radius = 0`` the arithmetic is that of a direct transcription of these formulas, to
the last bit (``x - 0.0`` and ``(e / e)`` are exact; squares are products, which are correctly
rounded where libm's ``pow(x, 2)`` need not be); tests check it with ``==``.

Input must be finite: a NaN position or neighbour raises ValueError (a neighbour at infinity is
simply out of range).

Outside the paper's model (documented choices, never NaN or inf):

* **inside the hull**: ``d^2(r, O)`` is replaced by the squared (disc) clearance to the outline,
  so the gradient pushes the robot back out along the outward normal (see
  :func:`~tugswarm.core.field_terms.hull_distance_term`); it equals the paper outside the hull.
* **collision states** -- ``beta_i < BETA_COLLISION`` (1e-300): some clearance is <= 0 (outside
  the workspace, discs overlapping, a coincident neighbour) or so close to it that eq. (16) would
  overflow. Then ``phi_i = gamma_i exp(-beta_i^(1/kappa))`` (= ``gamma_i`` at ``beta_i = 0``,
  the limit of ``phi_i``), and the gradient is a pure escape:
  ``grad phi_i = -(|grad gamma_i| + gamma_i / ds) e_hat`` with ``e_hat`` the unit vector of
  ``sum_j (1 - b_j) s_j`` over the obstacles in range, ``s_j`` the unit vector pointing from
  obstacle ``j`` to the robot (inward, ``-r/|r|``, for the wall). ``u = -k grad phi`` then moves
  the robot straight out of the collision, at least as fast as the goal alone would move it
  (``gamma_i > 0`` in every collision state when the params pass ``validate_against``: a pair
  in contact has ``c_ij >= nu dmin^3``, a robot at the wall is >= ds from the hull). Eq. (16)
  itself has no finite limit there for ``kappa > 2`` (``b`` is quadratic at contact, so the
  repulsion scales as ``d^(2/kappa - 1)``). A coincident neighbour has no direction (``s = 0``);
  if ``e_hat`` is undefined the gradient is ``grad gamma_i``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tugswarm.core.field_batch import neighbour_pairs, potential_batch
from tugswarm.core.field_params import (
    FieldParameterError,
    FieldParams,
    nu_for_spacing,
    spacing_tolerance_for_nu,
    spacing_warning,
)
from tugswarm.core.field_terms import (
    BETA_COLLISION,
    SD_TINY,
    grasp_quality,
    hull_distance_term,
    obstacle_function,
    pair_cost,
)
from tugswarm.core.geometry import Hull

__all__ = [
    "BETA_COLLISION",
    "FieldParameterError",
    "FieldParams",
    "beta",
    "gamma",
    "grasp_quality",
    "hull_distance_term",
    "neighbour_pairs",
    "nu_for_spacing",
    "obstacle_function",
    "pair_cost",
    "potential",
    "potential_batch",
    "spacing_tolerance_for_nu",
    "spacing_warning",
]

# One obstacle in range: (b, db/dd, s_x, s_y), s = grad of its clearance w.r.t. r_i.
_Obstacle = tuple[float, float, float, float]


def _neighbour_list(neighbours: Any) -> list:
    if isinstance(neighbours, np.ndarray):
        return neighbours.reshape(-1, 2).tolist()  # one C call: far cheaper than row indexing
    return [(float(q[0]), float(q[1])) for q in neighbours]


def _local(
    px: float, py: float, nbrs: list, hull: Hull | None, p: FieldParams
) -> tuple[float, float, float, list[_Obstacle]]:
    """``(gamma_i, d gamma/dx, d gamma/dy, obstacles in range)`` of one robot.

    With ``hull=None`` only the obstacles and the ``c_ij`` part of gamma are computed.
    """
    ds, ds2, scale, rho = p.ds, p.ds2, p.b_scale, p.robot_radius
    dmin, nu, two_rho = p.dmin, p.nu, 2.0 * p.robot_radius
    obstacles: list[_Obstacle] = []

    rn = math.sqrt(px * px + py * py)
    d = p.workspace_radius - rn - rho
    if d < ds:
        if d > 0.0:
            u = d * d - ds2
            u2 = u * u
            den = u2 + 1.0
            b = max(1.0 - scale * u2 / den, 0.0)
            db = -(scale * 4.0 * d * u) / (den * den)
        else:
            b = db = 0.0
        obstacles.append((b, db, -px / rn, -py / rn) if rn > 0.0 else (b, db, 0.0, 0.0))

    gamma = gx = gy = 0.0
    if hull is not None:
        qx, qy, on_edge, index, tx, ty, sd = hull._project_xy(px, py)
        e = sd - rho
        gamma = e * e
        if abs(sd) >= SD_TINY:
            coef = 2.0 * (e / sd)
            gx = coef * (px - qx)
            gy = coef * (py - qy)
        else:  # on (or within 1e-100 m of) the outline: direction from the boundary normal
            if on_edge:
                nx, ny = ty, -tx
            elif sd > 0.0:
                nx, ny = (px - qx) / sd, (py - qy) / sd
            else:
                nx, ny = hull._vertex_normals[index].tolist()
            gx = 2.0 * e * nx
            gy = 2.0 * e * ny

    for qjx, qjy in nbrs:
        dx = px - qjx
        dy = py - qjy
        dist = math.sqrt(dx * dx + dy * dy)
        d = dist - two_rho
        if not d < ds:
            if d != d:  # NaN: refuse rather than treat a broken estimate as "far away"
                raise ValueError(f"position/neighbours: non-finite neighbour ({qjx}, {qjy})")
            continue
        if dist > 0.0:
            sx = dx / dist
            sy = dy / dist
        else:
            sx = sy = 0.0
        if d > 0.0:
            u = d * d - ds2
            u2 = u * u
            den = u2 + 1.0
            b = max(1.0 - scale * u2 / den, 0.0)
            db = -(scale * 4.0 * d * u) / (den * den)
        else:
            b = db = 0.0
        obstacles.append((b, db, sx, sy))
        if d <= dmin:
            t = dmin - d
            gamma += nu * t**3
            w = -3.0 * nu * (t * t)
            gx += w * sx
            gy += w * sy

    if hull is None:
        return gamma, gx, gy, obstacles
    rq = math.sqrt(qx * qx + qy * qy)
    gm = hull.r_max - rq
    gamma += gm * gm
    if on_edge:
        w = -2.0 * gm * (tx * qx + ty * qy) / rq
        gx += w * tx
        gy += w * ty
    return gamma, gx, gy, obstacles


def _beta(obstacles: list[_Obstacle]) -> tuple[float, float, float]:
    """``beta_i`` and ``grad beta_i`` by the product rule (eq. 1), each product left to right.

    ``prod_{k != j} b_k`` is the running prefix ``b_0 ... b_{j-1}`` continued by ``math.prod``
    over ``b_{j+1} ...``: the same multiplications in the same order as the double loop of a
    direct transcription, in O(M) Python steps instead of O(M^2).
    """
    bs = [ob[0] for ob in obstacles]
    beta = math.prod(bs, start=1.0)
    bx = by = 0.0
    prefix = 1.0
    for j, (b, db, sx, sy) in enumerate(obstacles):
        w = math.prod(bs[j + 1 :], start=prefix) * db
        bx += w * sx
        by += w * sy
        prefix *= b
    return beta, bx, by


def _xy(position: Any) -> tuple[float, float]:
    if isinstance(position, np.ndarray):
        x, y = position.tolist()
        return float(x), float(y)
    return float(position[0]), float(position[1])


def beta(position: Any, neighbours: Any, params: FieldParams) -> tuple[float, np.ndarray]:
    """``beta_i`` (eq. 1: workspace wall and neighbours in range) and its gradient, for one robot.

    ``beta_i`` is in [0, 1]; it is 1 when no obstacle is within ``ds`` (clearance), 0 in contact.
    The hull plays no part in ``beta``.
    """
    px, py = _xy(position)
    obstacles = _local(px, py, _neighbour_list(neighbours), None, params)[3]
    value, bx, by = _beta(obstacles)
    return value, np.array((bx, by))


def gamma(
    position: Any, neighbours: Any, hull: Hull, params: FieldParams
) -> tuple[float, np.ndarray]:
    """Local goal function ``gamma_i`` (NOTES.md, decentralised eq. 4) and its gradient."""
    px, py = _xy(position)
    value, gx, gy, _ = _local(px, py, _neighbour_list(neighbours), hull, params)
    return value, np.array((gx, gy))


def potential(
    position: Any, neighbours: Any, hull: Hull, params: FieldParams
) -> tuple[float, np.ndarray]:
    """``phi_i`` and ``grad_i phi_i`` of one robot (eqs. 10, 16): what a tug's daemon calls.

    Args:
        position: (2,) the robot's position ``r_i`` in the barge body frame (m).
        neighbours: (M, 2) neighbours' positions in the same frame (M may be 0). Only those within
            ``params.neighbour_range`` (clearance < ds) are used; farther ones change nothing.
            Do not include the robot itself (it would count as a coincident neighbour).
        hull: the barge outline.
        params: field parameters (validated against ``hull`` once, by the caller).

    Returns:
        ``(phi, grad)``: float, and a new (2,) float array. Always finite for finite input
        within ~1e150 m of the barge; see the module docstring for the inside-hull and
        collision-state definitions.

    Raises:
        ValueError: naming ``position``/``neighbours`` when the result is not finite, which only
            non-finite (NaN, inf) or astronomically large input produces (checked on the
            result, so the hot path pays nothing for it).
    """
    px, py = _xy(position)
    g, gx, gy, obstacles = _local(px, py, _neighbour_list(neighbours), hull, params)
    b, bx, by = _beta(obstacles)
    inv_kappa = 1.0 / params.kappa
    damp = math.exp(-(b**inv_kappa))
    phi = g * damp
    if b >= BETA_COLLISION:
        rep = g / params.kappa * b ** (inv_kappa - 1.0)
        rx = damp * (gx - rep * bx)
        ry = damp * (gy - rep * by)
    else:
        ex = ey = 0.0
        for ob in obstacles:
            w = 1.0 - ob[0]
            ex += w * ob[2]
            ey += w * ob[3]
        norm = math.sqrt(ex * ex + ey * ey)
        if norm == 0.0:
            rx, ry = gx, gy
        else:
            mag = math.sqrt(gx * gx + gy * gy) + g / params.ds
            rx = -mag * (ex / norm)
            ry = -mag * (ey / norm)
    if not (math.isfinite(phi) and math.isfinite(rx) and math.isfinite(ry)):
        raise ValueError(
            f"position/neighbours: non-finite field (phi = {phi}, grad = ({rx}, {ry})) from "
            f"position {px, py} with {len(obstacles)} obstacles in range: input must be finite"
        )
    return phi, np.array((rx, ry))

