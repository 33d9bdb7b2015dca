"""Control laws: how a robot turns the field into a velocity, selectable by name (``[controller] law``).

A law maps the robots' positions (barge body frame), which of them are attached, the hull and the field
parameters to velocities, for a whole batch at once (:class:`ControlLaw`). Batches may hold many
independent trials side by side: ``groups`` gives each robot's trial, and robots of different groups never
see each other (:func:`grouped_potential`). A law must stay decentralised: robot ``i``'s velocity may
depend only on its own state and on robots of its group within the sensing range.

A tug's daemon needs one row only, its own, every control period. A law may offer that directly
(:class:`OneRobotLaw`, optional); :func:`velocity_of_one` uses it, or falls back to the batch with the own
robot as row 0. The batch costs what it costs for all rows (milliseconds for ``capture``), so a law meant to
run in daemons should implement the one-robot form; ``paper`` and ``capture`` (``law_capture_one.py``) do, and
their tests check it equals the batch's row 0.

``paper`` (:class:`PaperLaw`) is the reference: the paper's ``u_i = -k grad_i phi_i`` (eq. 11), with an
optional speed limit (a saturation that keeps the direction). New laws register themselves in
:data:`LAWS`; :func:`make_law` builds one by name, and ``tugswarm study --laws a,b`` runs each on the
same trials.
"""

from __future__ import annotations

import math
from collections.abc import Callable
import dataclasses
import inspect
from dataclasses import dataclass
from typing import Any, Protocol, get_type_hints, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from tugswarm.core.field import potential, potential_batch
# The reference's private evaluation over a given pair list: grouping only changes which pairs exist, so
# reusing it keeps the arithmetic identical to potential_batch (a rename there fails the import loudly).
from tugswarm.core.field_batch import _QUERY_SLACK, _field, _in_range, _Scratch
from tugswarm.core.field_pairs import candidate_pairs
from tugswarm.core.field_params import FieldParams
from tugswarm.core.geometry import Hull

__all__ = [
    "ControlLaw",
    "LAWS",
    "OneRobotLaw",
    "PaperLaw",
    "grouped_pairs",
    "grouped_potential",
    "law_options",
    "make_law",
    "register_law",
    "saturate",
    "steer_of_one",
    "velocity_of_one",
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


@runtime_checkable
class OneRobotLaw(Protocol):
    """Optional for a :class:`ControlLaw`: one robot's velocity without evaluating the whole batch.

    Not part of :class:`ControlLaw` itself, so laws without it stay valid (:func:`velocity_of_one`
    falls back to their batch form).
    """

    def velocity_of_one(
        self,
        own: NDArray[np.float64],
        neighbours: NDArray[np.float64],
        neighbours_attached: NDArray[np.bool_],
        hull: Hull,
        params: FieldParams,
        field: tuple[float, NDArray[np.float64]] | None = None,
    ) -> NDArray[np.float64]:
        """(2,) velocity [m/s] of the free robot at ``own`` (2,) among ``neighbours`` (M, 2).

        Must equal ``velocities(vstack([own, neighbours]), [False, *neighbours_attached], hull,
        params)[0]`` to round-off. ``field``, when the caller has it, is
        ``tugswarm.core.field.potential(own, neighbours, hull, params)``: laws built on the paper's
        field use it instead of evaluating it again; others ignore it.
        """
        ...


def velocity_of_one(
    law: ControlLaw,
    own: NDArray[np.float64],
    neighbours: NDArray[np.float64],
    neighbours_attached: NDArray[np.bool_] | None,
    hull: Hull,
    params: FieldParams,
    field: tuple[float, NDArray[np.float64]] | None = None,
    announcements: Any = None,
) -> NDArray[np.float64]:
    """The free robot ``own``'s (2,) velocity under ``law``: its :class:`OneRobotLaw` form if it has one,
    else its batch with ``own`` as row 0 (never attached) and ``neighbours_attached`` (None = none).

    ``announcements``: per neighbour what it announced (the ``capture`` law's relay: ``(ccw, cw, hint_ccw,
    hint_cw)`` arc coordinates, each None when not announced), handed to a law whose ``hears_announcements`` is true (its one-robot form
    takes them as ``announcements=``); other laws never see them."""
    nbrs, attached_n = _neighbour_arrays(neighbours, neighbours_attached)
    one = getattr(law, "velocity_of_one", None)
    if one is not None:
        if announcements is not None and getattr(law, "hears_announcements", False):
            return np.asarray(one(own, nbrs, attached_n, hull, params, field, announcements=announcements), dtype=float)
        return np.asarray(one(own, nbrs, attached_n, hull, params, field), dtype=float)
    positions = np.vstack([np.asarray(own, dtype=float).reshape(1, 2), nbrs])
    attached = np.concatenate([[False], attached_n])
    return np.asarray(law.velocities(positions, attached, hull, params)[0], dtype=float)


def steer_of_one(
    law: ControlLaw,
    own: NDArray[np.float64],
    neighbours: NDArray[np.float64],
    neighbours_attached: NDArray[np.bool_] | None,
    hull: Hull,
    params: FieldParams,
    field: tuple[float, NDArray[np.float64]] | None = None,
    announcements: Any = None,
    kept: Any = None,
    t_s: float = 0.0,
) -> tuple[NDArray[np.float64], Any]:
    """:func:`velocity_of_one` and what the law keeps for the robot's next step: a law with a
    ``steer_of_one`` form (the ``capture`` law: with ``relay_keep`` the relayed point it steers by, fed
    ``kept`` from the step before and the time ``t_s`` [s]) says what; every other law keeps nothing (None)."""
    steer = getattr(law, "steer_of_one", None)
    if steer is None:
        return velocity_of_one(law, own, neighbours, neighbours_attached, hull, params, field, announcements), None
    nbrs, attached_n = _neighbour_arrays(neighbours, neighbours_attached)
    u, kept_now = steer(own, nbrs, attached_n, hull, params, announcements, kept, t_s)
    return np.asarray(u, dtype=float), kept_now


def _neighbour_arrays(neighbours: Any, neighbours_attached: Any) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(M, 2) neighbour positions and (M,) attached flags (None: none attached)."""
    nbrs = np.asarray(neighbours, dtype=float).reshape(-1, 2)
    attached_n = np.zeros(len(nbrs), dtype=bool) if neighbours_attached is None else np.asarray(neighbours_attached, dtype=bool)
    return nbrs, attached_n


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


def _group_candidates(x: NDArray[np.float64], y: NDArray[np.float64], gid: NDArray[np.int64],
                      cut: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Candidate pairs ``i < j`` (sorted by ``(i, j)``) closer than ``cut`` within each group.

    The search runs on a copy in which the groups are laid out on a square lattice, a lattice step apart
    that exceeds the groups' extent plus ``cut``, so no pair of different groups is ever closer than
    ``cut`` there; only the candidates are taken from it (the field recomputes every distance from the
    true positions), and a same-group filter makes the separation a belt-and-braces matter.
    """
    groups = int(gid.max()) + 1 if len(gid) else 1
    extent = float(max(np.abs(x).max(initial=0.0), np.abs(y).max(initial=0.0)))
    step = 2.0 * extent + 1.01 * cut + 1.0
    side = int(np.ceil(np.sqrt(groups)))
    sx = x + (gid % side) * step
    sy = y + (gid // side) * step
    i, j = candidate_pairs(np.ascontiguousarray(sx), np.ascontiguousarray(sy), cut)
    same = gid[i] == gid[j]
    if not np.all(same):
        i, j = i[same], j[same]
    return i, j


def grouped_pairs(
    positions: NDArray[np.float64], groups: NDArray[np.int64], params: FieldParams
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Pairs ``i < j`` of the same group whose clearance is below ``ds``, sorted by ``(i, j)``.

    Same contract as :func:`tugswarm.core.field.neighbour_pairs` (which it equals for one group), with
    ``dx, dy, dist`` computed from the true positions.
    """
    p = np.asarray(positions, dtype=float)
    x, y = np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1])
    i, j = _group_candidates(x, y, np.asarray(groups, dtype=np.int64),
                             params.neighbour_range * (1.0 + _QUERY_SLACK))
    return tuple(np.array(a) for a in _in_range(x, y, i, j, params))  # type: ignore[return-value]


def grouped_potential(
    positions: Any, hull: Hull, params: FieldParams, groups: Any = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``phi_i`` and ``grad_i phi_i`` for many independent trials flattened into one (M, 2) array.

    With ``groups=None`` this is :func:`tugswarm.core.field.potential_batch` itself. With ``groups`` (M,)
    the reference's own evaluation of the field terms runs over the pairs of :func:`grouped_pairs` (robots
    of different groups never see each other), so each group's rows equal ``potential_batch`` of that group
    alone, bit for bit (``tests/core/test_laws.py``).
    """
    if groups is None:
        return potential_batch(positions, hull, params)
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or not np.all(np.isfinite(p)):
        raise ValueError(f"positions: must be a finite (M, 2) array, got shape {p.shape}")
    x, y = np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1])
    i, j = _group_candidates(x, y, np.asarray(groups, dtype=np.int64),
                             params.neighbour_range * (1.0 + _QUERY_SLACK))
    work = _Scratch()
    return _field(x, y, hull, params, _in_range(x, y, i, j, params, work), work)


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

    def velocity_of_one(
        self,
        own: NDArray[np.float64],
        neighbours: NDArray[np.float64],
        neighbours_attached: NDArray[np.bool_],
        hull: Hull,
        params: FieldParams,
        field: tuple[float, NDArray[np.float64]] | None = None,
    ) -> NDArray[np.float64]:
        """:class:`OneRobotLaw`: the scalar field (plain Python, tens of microseconds), same saturation.

        The neighbours' attached flags change nothing: in the paper's field an attached robot is an
        obstacle like any other.
        """
        _, grad = potential(own, neighbours, hull, params) if field is None else field
        u = -params.k * grad
        speed = math.hypot(u[0], u[1])
        limit = self.speed_limit_mps
        return u * (limit / speed) if limit is not None and speed > limit else u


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


NOT_OPTIONS = frozenset({"name", "own_index"})
"""Factory parameters that are not a fleet's law options: ``name`` is the registry's, and ``own_index`` is one
robot's identity (its sweep parity), set per tug from its fleet index (``for_robot``), never fleet-wide."""


def _factory(name: str) -> Callable[..., ControlLaw]:
    """The factory registered as ``name``; a ValueError naming ``law`` when there is none."""
    try:
        return LAWS[name]
    except KeyError:
        raise ValueError(f"law: unknown law {name!r} (known: {', '.join(sorted(LAWS))})") from None


def law_options(name: str) -> dict[str, Any]:
    """The keyword options the law ``name`` accepts (``[controller.law_options]``): option -> its type.

    A dataclass factory's init fields (their annotations), else the factory's keyword parameters
    (annotation, ``Any`` when there is none), less :data:`NOT_OPTIONS`.

    Raises:
        ValueError: naming ``law`` when no law has that name.
    """
    factory = _factory(name)
    if dataclasses.is_dataclass(factory) and isinstance(factory, type):
        hints = get_type_hints(factory)
        return {f.name: hints[f.name] for f in dataclasses.fields(factory) if f.init and f.name not in NOT_OPTIONS}
    params = inspect.signature(factory).parameters.values()
    return {p.name: (Any if p.annotation is inspect.Parameter.empty else p.annotation) for p in params
            if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and p.name not in NOT_OPTIONS}


def make_law(name: str, **options: Any) -> ControlLaw:
    """Build the law registered as ``name`` with its keyword options.

    Raises:
        ValueError: naming ``law`` when no law has that name.
    """
    return _factory(name)(**options)


import tugswarm.core.law_capture  # noqa: E402,F401  (registers "capture"; it imports this module's helpers)
