"""Control laws: how a robot turns the field into a velocity, selectable by name (``[controller] law``).

A law maps the robots' positions (barge body frame), which of them are attached, the hull and the field
parameters to velocities, for a whole batch at once (:class:`ControlLaw`). Batches may hold many
independent trials side by side: ``groups`` gives each robot's trial, and robots of different groups never
see each other (:func:`grouped_potential`). A law must stay decentralised: robot ``i``'s velocity may
depend only on its own state and on robots of its group within the sensing range.

``paper`` (:class:`PaperLaw`) is the reference: the paper's ``u_i = -k grad_i phi_i`` (eq. 11), with an
optional speed limit (a saturation that keeps the direction). New laws register themselves in
:data:`LAWS`; :func:`make_law` builds one by name, and ``tugswarm study --laws a,b`` runs each on the
same trials.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from tugswarm.core.field import potential_batch
from tugswarm.core.field_params import FieldParams
from tugswarm.core.field_terms import (
    BETA_COLLISION,
    distance_term_from,
    grasp_term_from,
    obstacle_function,
    pair_cost,
)
from tugswarm.core.geometry import Hull

__all__ = [
    "ControlLaw",
    "LAWS",
    "PaperLaw",
    "grouped_pairs",
    "grouped_potential",
    "make_law",
    "register_law",
    "saturate",
]


@runtime_checkable
class ControlLaw(Protocol):
    """A batched control law (see the module doc)."""

    name: str

    def velocities(
        self,
        positions: NDArray[np.float64],
        attached: NDArray[np.bool_],
        hull: Hull,
        params: FieldParams,
        groups: NDArray[np.int64] | None = None,
    ) -> NDArray[np.float64]:
        """(M, 2) velocities [m/s] in the body frame for (M, 2) positions; attached robots get 0."""
        ...


def saturate(velocity: NDArray[np.float64], speed_limit_mps: Any) -> NDArray[np.float64]:
    """Scale each row of ``velocity`` down to at most ``speed_limit_mps`` (scalar or (M,)), keeping direction.

    ``None`` or ``inf`` means no limit. Rows already within the limit are returned unchanged (bit for bit).
    """
    if speed_limit_mps is None:
        return velocity
    limit = np.broadcast_to(np.asarray(speed_limit_mps, dtype=float), velocity.shape[:1])
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    over = speed > limit
    if not np.any(over):
        return velocity
    scale = np.where(over, limit / np.where(over, speed, 1.0), 1.0)
    return velocity * scale[:, None]


def grouped_pairs(
    positions: NDArray[np.float64], groups: NDArray[np.int64], params: FieldParams
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Pairs ``i < j`` of the same group whose clearance is below ``ds``, sorted by ``(i, j)``.

    Same contract as :func:`tugswarm.core.field.neighbour_pairs` (which it equals for one group), with
    ``dx, dy, dist`` computed from the true positions. The search itself runs on a copy in which group
    ``g`` is shifted by ``g`` times a stride far larger than the workspace plus the sensing range, so a
    KD-tree only ever returns pairs within one group.
    """
    from scipy.spatial import cKDTree  # imported here: only the batch path needs it

    p = np.asarray(positions, dtype=float)
    gid = np.asarray(groups, dtype=np.int64)
    n = len(p)
    empty = np.zeros(0, dtype=np.int64)
    if n < 2:
        return empty, empty, np.zeros(0), np.zeros(0), np.zeros(0)
    reach = params.neighbour_range
    extent = float(np.max(np.abs(p))) if n else 0.0
    stride = 4.0 * (extent + reach) + 1.0
    shifted = p.copy()
    shifted[:, 0] += gid * stride
    tree = cKDTree(shifted, balanced_tree=False, compact_nodes=False)
    raw = tree.query_pairs(reach * (1.0 + 1e-9) + 1e-9 * stride * (gid.max() + 1), output_type="ndarray")
    if len(raw) == 0:
        return empty, empty, np.zeros(0), np.zeros(0), np.zeros(0)
    raw = raw[gid[raw[:, 0]] == gid[raw[:, 1]]]
    lo = np.minimum(raw[:, 0], raw[:, 1]).astype(np.int64)
    hi = np.maximum(raw[:, 0], raw[:, 1]).astype(np.int64)
    key = np.sort(lo * n + hi)
    i = key // n
    j = key - i * n
    dx = p[i, 0] - p[j, 0]
    dy = p[i, 1] - p[j, 1]
    dist = np.sqrt(dx * dx + dy * dy)
    keep = dist - 2.0 * params.robot_radius < params.ds
    return i[keep], j[keep], dx[keep], dy[keep], dist[keep]


def grouped_potential(
    positions: Any, hull: Hull, params: FieldParams, groups: Any = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``phi_i`` and ``grad_i phi_i`` for many independent trials flattened into one (M, 2) array.

    With ``groups=None`` this is :func:`tugswarm.core.field.potential_batch` itself. With ``groups`` (M,)
    it repeats that function's composition of the field terms (same operations, same order) over the
    pairs of :func:`grouped_pairs`, so each group's rows equal ``potential_batch`` of that group alone;
    ``tests/core/test_laws.py`` checks the equality to 1e-12 against the reference.
    """
    if groups is None:
        return potential_batch(positions, hull, params)
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or not np.all(np.isfinite(p)):
        raise ValueError(f"positions: must be a finite (M, 2) array, got shape {p.shape}")
    n = len(p)
    rho, ds = params.robot_radius, params.ds
    x, y = p[:, 0], p[:, 1]
    rn = np.sqrt(x * x + y * y)
    b0, db0 = obstacle_function(params.workspace_radius - rn - rho, ds)
    with np.errstate(invalid="ignore", divide="ignore"):
        s0 = np.where((rn > 0.0)[:, None], -p / rn[:, None], 0.0)
        ratio0 = np.where(b0 > 0.0, db0 / b0, 0.0)
    proj = hull.closest_boundary_points(p)
    h, grad_h = distance_term_from(p, proj, rho)
    g, grad_g = grasp_term_from(proj, hull.r_max)

    i, j, dx, dy, dist = grouped_pairs(p, np.asarray(groups, dtype=np.int64), params)
    d = dist - 2.0 * rho
    with np.errstate(invalid="ignore", divide="ignore"):
        sx = np.where(dist > 0.0, dx / dist, 0.0)
        sy = np.where(dist > 0.0, dy / dist, 0.0)
    b, db = obstacle_function(d, ds)
    c, dc = pair_cost(d, params.dmin, params.nu)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(b > 0.0, db / b, 0.0)

    def both(w: np.ndarray) -> np.ndarray:
        return np.bincount(i, w, n) + np.bincount(j, w, n)

    def signed(w: np.ndarray) -> np.ndarray:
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
    if np.any(hit):  # the reference's escape fallback for collision states
        esc = (1.0 - b0)[:, None] * s0 + np.column_stack((signed((1.0 - b) * sx), signed((1.0 - b) * sy)))
        norm = np.sqrt(esc[:, 0] * esc[:, 0] + esc[:, 1] * esc[:, 1])
        mag = np.sqrt(grad_gamma[:, 0] ** 2 + grad_gamma[:, 1] ** 2) + gamma / ds
        with np.errstate(invalid="ignore", divide="ignore"):
            escape = np.where((norm > 0.0)[:, None], -mag[:, None] * (esc / norm[:, None]), grad_gamma)
        grad = np.where(hit[:, None], escape, grad)
    return phi, grad


@dataclass(frozen=True, slots=True)
class PaperLaw:
    """The paper's law ``u_i = -k grad_i phi_i`` (eq. 11), saturated at ``speed_limit_mps`` if given."""

    speed_limit_mps: float | None = None
    """Saturation of the commanded speed [m/s] (direction kept); None = the paper's unlimited integrator."""
    name: str = "paper"

    def __post_init__(self) -> None:
        if self.speed_limit_mps is not None and not self.speed_limit_mps > 0:
            raise ValueError(f"speed_limit_mps: must be > 0 or None, got {self.speed_limit_mps}")

    def velocities(
        self,
        positions: NDArray[np.float64],
        attached: NDArray[np.bool_],
        hull: Hull,
        params: FieldParams,
        groups: NDArray[np.int64] | None = None,
    ) -> NDArray[np.float64]:
        _, grad = grouped_potential(positions, hull, params, groups)
        velocity = saturate(-params.k * grad, self.speed_limit_mps)
        return np.where(np.asarray(attached, dtype=bool)[:, None], 0.0, velocity)


LAWS: dict[str, Callable[..., ControlLaw]] = {"paper": PaperLaw}
"""Registry: law name (as in ``[controller] law``) -> factory taking keyword options."""


def register_law(name: str, factory: Callable[..., ControlLaw]) -> None:
    """Add a law to :data:`LAWS` under ``name``.

    Raises:
        ValueError: naming ``name`` if it is already taken.
    """
    if name in LAWS:
        raise ValueError(f"name: law {name!r} is already registered")
    LAWS[name] = factory


def make_law(name: str, **options: Any) -> ControlLaw:
    """Build the law registered as ``name`` with its keyword options.

    Raises:
        ValueError: naming ``law`` when no law has that name.
    """
    try:
        factory = LAWS[name]
    except KeyError:
        raise ValueError(f"law: unknown law {name!r} (known: {', '.join(sorted(LAWS))})") from None
    return factory(**options)


import tugswarm.core.law_capture  # noqa: E402,F401  (registers "capture"; it imports this module's helpers)
