"""Parameters of the paper's potential field, and eq. (15)'s bound on ``nu`` for a wanted spacing.

Units: metres for every distance, ``nu`` in 1/m (so ``c_ij = nu (dmin - d)^3`` is in m^2 like the
rest of ``gamma``), ``k`` in 1/s (``grad phi`` is in m, ``u = -k grad phi`` in m/s), ``kappa``
dimensionless. How the parameters relate to a particular hull is checked by
:meth:`FieldParams.validate_against`, once, by whoever builds both (config loading).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tugswarm.core.geometry import Hull

__all__ = [
    "FieldParameterError",
    "FieldParams",
    "nu_for_spacing",
    "spacing_tolerance_for_nu",
    "spacing_warning",
]


class FieldParameterError(ValueError):
    """A field parameter out of range; ``parameter`` is its name (as in :class:`FieldParams`)."""

    def __init__(self, parameter: str, message: str) -> None:
        super().__init__(f"{parameter}: {message}")
        self.parameter = parameter


def _real(name: str, value: object) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(
        value, (int, float, np.integer, np.floating)
    ):
        raise FieldParameterError(name, f"must be a real number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise FieldParameterError(name, f"must be finite, got {x!r}")
    return x


@dataclass(frozen=True, slots=True)
class FieldParams:
    """Parameters of the field (NOTES.md notation), validated on construction.

    ``robot_radius`` (``rho``) turns the paper's point robots into discs: every distance the field
    uses becomes a *clearance* (hull-to-hull gap). Robot-robot: ``|r_i - r_j| - 2 rho`` (in ``b``
    and ``c_ij``); workspace: ``R - |r_i| - rho``; barge: ``sd(r_i) - rho`` with ``sd`` the signed
    distance to the barge outline, so contact is the disc touching the barge. ``ds`` and ``dmin``
    are clearances too; for ``rho = 0`` all of this is the paper exactly.

    Raises:
        FieldParameterError: (a ValueError) naming the parameter when a value is out of range.
    """

    ds: float
    """Range of the obstacle functions, the paper's sensing range ``d_s`` (clearance, m)."""
    dmin: float
    """Spacing below which ``c_ij`` penalises a pair (clearance, m); ``0 < dmin < ds``."""
    nu: float
    """Weight of ``c_ij = nu (dmin - d)^3`` (1/m); see :func:`nu_for_spacing`."""
    kappa: float
    """Sharpening exponent of ``phi = gamma exp(-beta^(1/kappa))``; ``kappa > 1``."""
    k: float
    """Gain of the control law ``u = -k grad phi`` (> 0)."""
    workspace_radius: float
    """Radius ``R`` of the disc workspace centred on the barge's centre of mass (m)."""
    robot_radius: float = 0.0
    """Disc radius ``rho`` of each tug (m); 0 is the paper's point robot."""

    ds2: float = field(init=False, repr=False, compare=False)
    """``ds * ds`` (precomputed for the hot path)."""
    b_scale: float = field(init=False, repr=False, compare=False)
    """``(1 + ds**4) / ds**4``, the normalisation of ``b``."""

    def __post_init__(self) -> None:
        values = {}
        for name in ("ds", "dmin", "nu", "kappa", "k", "workspace_radius", "robot_radius"):
            values[name] = _real(name, getattr(self, name))
            object.__setattr__(self, name, values[name])
        if values["ds"] <= 0.0:
            raise FieldParameterError("ds", f"must be > 0, got {values['ds']}")
        if not 0.0 < values["dmin"] < values["ds"]:
            raise FieldParameterError(
                "dmin", f"must satisfy 0 < dmin < ds = {values['ds']}, got {values['dmin']}"
            )
        if values["nu"] <= 0.0:
            raise FieldParameterError("nu", f"must be > 0, got {values['nu']}")
        if values["kappa"] <= 1.0:
            raise FieldParameterError("kappa", f"must be > 1, got {values['kappa']}")
        if values["k"] <= 0.0:
            raise FieldParameterError("k", f"must be > 0, got {values['k']}")
        if values["robot_radius"] < 0.0:
            raise FieldParameterError(
                "robot_radius", f"must be >= 0, got {values['robot_radius']}"
            )
        if values["workspace_radius"] <= 0.0:
            raise FieldParameterError(
                "workspace_radius", f"must be > 0, got {values['workspace_radius']}"
            )
        ds4 = values["ds"] ** 4
        object.__setattr__(self, "ds2", values["ds"] * values["ds"])
        object.__setattr__(self, "b_scale", (1.0 + ds4) / ds4)

    @property
    def neighbour_range(self) -> float:
        """Centre-to-centre distance within which a neighbour affects the field: ``ds + 2 rho``
        (m). A daemon must hear every tug this close; farther ones change nothing."""
        return self.ds + 2.0 * self.robot_radius

    def min_workspace_radius(self, hull: Hull) -> float:
        """Smallest ``R`` for which a tug touching the hull anywhere is out of the workspace
        wall's range: ``r_max + 2 rho + ds`` (so the wall cannot shift the goal set on dO)."""
        return hull.r_max + 2.0 * self.robot_radius + self.ds

    def validate_against(self, hull: Hull) -> None:
        """Check that the hull fits in the workspace with margin (see :meth:`min_workspace_radius`).

        Raises:
            FieldParameterError: naming ``workspace_radius`` (with the value needed) otherwise.
        """
        need = self.min_workspace_radius(hull)
        if self.workspace_radius < need:
            raise FieldParameterError(
                "workspace_radius",
                f"{self.workspace_radius} is too small for this hull: need >= r_max + "
                f"2 robot_radius + ds = {hull.r_max} + {2.0 * self.robot_radius} + {self.ds} "
                f"= {need}",
            )


def nu_for_spacing(dmin: float, tolerance: float, workspace_radius: float) -> float:
    """Eq. (15): the ``nu`` above which no critical point has a pair closer than ``dmin - tolerance``.

    With ``d = dmin - tolerance`` the wanted spacing, eq. (15) reads
    ``nu > 4 R / (3 (dmin - d)^2) = 4 R / (3 tolerance^2)``; this returns that bound (a ``nu``
    equal to it is not enough, the inequality is strict). It is a sufficient condition derived
    from worst-case gradient bounds (``|grad d^2| <= 2R``, ``|grad g| < 2R``), not the spacing a
    run will show.

    Raises:
        FieldParameterError: naming ``tolerance`` unless ``0 < tolerance <= dmin``, or
            ``dmin`` / ``workspace_radius`` unless positive.
    """
    dmin = _real("dmin", dmin)
    tolerance = _real("tolerance", tolerance)
    radius = _real("workspace_radius", workspace_radius)
    if dmin <= 0.0:
        raise FieldParameterError("dmin", f"must be > 0, got {dmin}")
    if radius <= 0.0:
        raise FieldParameterError("workspace_radius", f"must be > 0, got {radius}")
    if not 0.0 < tolerance <= dmin:
        raise FieldParameterError(
            "tolerance", f"must satisfy 0 < tolerance <= dmin = {dmin}, got {tolerance}"
        )
    return 4.0 * radius / (3.0 * tolerance * tolerance)


def spacing_tolerance_for_nu(nu: float, workspace_radius: float) -> float:
    """Inverse of eq. (15): the tolerance ``sqrt(4 R / (3 nu))`` that a given ``nu`` guarantees
    (pairs at critical points are at least ``dmin`` minus this apart; >= dmin means no guarantee)."""
    nu = _real("nu", nu)
    radius = _real("workspace_radius", workspace_radius)
    if nu <= 0.0:
        raise FieldParameterError("nu", f"must be > 0, got {nu}")
    if radius <= 0.0:
        raise FieldParameterError("workspace_radius", f"must be > 0, got {radius}")
    return math.sqrt(4.0 * radius / (3.0 * nu))


def spacing_warning(params: FieldParams, tolerance: float) -> str | None:
    """A warning when ``params.nu`` does not satisfy eq. (15) for ``tolerance``, else None.

    The message gives the ``nu`` needed and the ``nu`` configured, and what the configured one
    guarantees. The core does not log; the caller (config loading) decides what to do with it.

    Raises:
        FieldParameterError: naming ``tolerance`` unless ``0 < tolerance <= params.dmin``.
    """
    need = nu_for_spacing(params.dmin, tolerance, params.workspace_radius)
    if params.nu > need:
        return None
    have = spacing_tolerance_for_nu(params.nu, params.workspace_radius)
    spacing = params.dmin - have
    guarantee = (
        f"only guarantees spacing >= dmin - {have:.4g} = {spacing:.4g} m"
        if spacing > 0.0
        else "guarantees no spacing at all (its tolerance exceeds dmin)"
    )
    return (
        f"nu = {params.nu:g} is below eq. (15)'s bound for spacing tolerance {tolerance:g} m: "
        f"keeping neighbours >= dmin - tolerance = {params.dmin - tolerance:.4g} m apart needs "
        f"nu > 4 R / (3 tolerance^2) = {need:.6g} (R = {params.workspace_radius:g} m); "
        f"configured nu = {params.nu:g} {guarantee}"
    )
