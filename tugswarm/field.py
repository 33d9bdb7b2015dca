"""Public face of the paper's potential field (Esposito, "the approach problem"; NOTES.md).

Re-exports the pure core (:mod:`tugswarm.core.geometry`, :mod:`tugswarm.core.field` and its
helpers) so callers need one import::

    from tugswarm.field import FieldParams, Hull, potential, potential_batch

    hull = Hull.rectangle(2.0, 1.0)
    params = FieldParams(ds=1.0, dmin=0.25, nu=10.0, kappa=2.0, k=0.1, workspace_radius=6.0)
    params.validate_against(hull)
    phi, grad = potential(position, neighbours, hull, params)   # one tug (daemon)
    phis, grads = potential_batch(positions, hull, params)      # every robot (simulation)
    warning = spacing_warning(params, tolerance=0.05)          # eq. (15), None when nu suffices
"""

from __future__ import annotations

from tugswarm.core.field import (
    BETA_COLLISION,
    FieldParameterError,
    FieldParams,
    beta,
    gamma,
    grasp_quality,
    hull_distance_term,
    neighbour_pairs,
    nu_for_spacing,
    obstacle_function,
    pair_cost,
    potential,
    potential_batch,
    spacing_tolerance_for_nu,
    spacing_warning,
)
from tugswarm.core.geometry import BoundaryPoint, BoundaryProjection, Hull, HullError

__all__ = [
    "BETA_COLLISION",
    "BoundaryPoint",
    "BoundaryProjection",
    "FieldParameterError",
    "FieldParams",
    "Hull",
    "HullError",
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
