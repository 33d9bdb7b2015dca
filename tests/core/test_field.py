"""The field's pieces one by one (b, c, g, d^2, beta), the parameters and eq. (15)'s helpers.

The assembled potential (finite differences, exact transcription, batch, decentralisation, edge
cases) is in test_field_potential.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tugswarm.field import (
    FieldParameterError,
    FieldParams,
    Hull,
    beta,
    gamma,
    grasp_quality,
    hull_distance_term,
    nu_for_spacing,
    obstacle_function,
    pair_cost,
    spacing_tolerance_for_nu,
    spacing_warning,
)

PAPER = {"ds": 1.0, "dmin": 0.25, "nu": 10.0, "kappa": 2.0, "k": 0.1, "workspace_radius": 6.0}
RECT = Hull.rectangle(2.0, 1.0)
SHIP = Hull.from_vertices([(2.0, 0.0), (0.5, 0.75), (-1.5, 0.75), (-1.5, -0.75), (0.5, -0.75)])


# ------------------------------------------------------------------------------------ b(d)
@pytest.mark.parametrize("ds", [0.3, 1.0, 2.5])
def test_obstacle_function_shape(ds: float) -> None:
    d = np.linspace(-1.0, 2.0 * ds, 20001)
    b, db = obstacle_function(d, ds)
    assert np.all((b >= 0.0) & (b <= 1.0))
    assert np.all(b[d <= 0.0] == 0.0) and np.all(db[d <= 0.0] == 0.0)
    assert np.all(b[d >= ds] == 1.0) and np.all(db[d >= ds] == 0.0)
    inside = (d > 0.0) & (d < ds)
    assert np.all(np.diff(b[inside]) >= 0.0) and np.all(db[inside] >= 0.0)  # monotone
    b0, _ = obstacle_function(0.0, ds)
    assert b0 == 0.0
    # b -> 0 at contact, quadratically: b ~ 2 d^2 / (ds^2 (1 + ds^4)). The paper's form computes
    # b as 1 - (something close to 1), so its absolute error is ~1e-16 (not relative).
    eps = np.array([1e-2, 1e-4, 1e-6]) * ds
    beps, _ = obstacle_function(eps, ds)
    np.testing.assert_allclose(beps, 2 * eps**2 / (ds**2 * (1 + ds**4)), rtol=1e-3, atol=1e-15)
    # C1 at ds: value -> 1 and slope -> 0 from the left, slope 0 on the right
    left = ds * (1.0 - np.array([1e-3, 1e-5, 1e-7]))
    bl, dbl = obstacle_function(left, ds)
    assert np.all(np.diff(1.0 - bl) < 0.0) and np.all(np.diff(dbl) < 0.0)
    assert dbl[-1] < 1e-3 * dbl[0] and 1.0 - bl[-1] < 1e-10  # slope -> 0 linearly, 1 - b ~ d^2


@given(ds=st.floats(0.2, 3.0), frac=st.floats(1e-3, 1.0 - 1e-3))
@settings(derandomize=True, max_examples=300, deadline=None)
def test_obstacle_derivative_matches_finite_difference(ds: float, frac: float) -> None:
    d, h = frac * ds, 1e-7 * ds
    _, db = obstacle_function(d, ds)
    fd = (obstacle_function(d + h, ds)[0] - obstacle_function(d - h, ds)[0]) / (2 * h)
    # central difference: truncation h^2 |b'''| / 6 and rounding 1e-16 / h; both << 1e-6 / ds
    assert abs(fd - db) <= 1e-6 * (1.0 + abs(db)) / ds


# ------------------------------------------------------------------------------------ c_ij
def test_pair_cost() -> None:
    d = np.array([-0.1, 0.0, 0.1, 0.25, 0.3, 5.0])
    c, dc = pair_cost(d, 0.25, 10.0)
    np.testing.assert_array_equal(c, [10 * 0.35**3, 10 * 0.25**3, 10 * 0.15**3, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(dc[3:], 0.0)
    h = 1e-7
    for x in (0.01, 0.1, 0.2):
        fd = (pair_cost(x + h, 0.25, 10.0)[0] - pair_cost(x - h, 0.25, 10.0)[0]) / (2 * h)
        assert abs(fd - pair_cost(x, 0.25, 10.0)[1]) < 1e-6
    # C2 at dmin: the second derivative 6 nu (dmin - d) -> 0
    eps = 1e-6
    assert abs(pair_cost(0.25 - eps, 0.25, 10.0)[1]) < 1e-9


# ------------------------------------------------------------------------------------ g and d^2
@st.composite
def hull_and_points(draw: st.DrawFn) -> tuple[Hull, np.ndarray]:
    n = draw(st.integers(3, 8))
    radius = draw(st.floats(0.3, 10.0))
    rotation = draw(st.floats(0.0, 2 * math.pi))
    squash = draw(st.floats(0.3, 1.0))
    v = Hull.regular_polygon(n, radius, rotation).vertices * [1.0, squash]
    shift = draw(st.floats(-0.3, 0.3)) * radius * squash  # centre of mass off the centroid
    hull = Hull.from_vertices(v + [0.0, shift])
    seed = draw(st.integers(0, 2**32 - 1))
    pts = np.random.default_rng(seed).uniform(-3.0, 3.0, size=(64, 2)) * hull.r_max
    return hull, pts


@given(case=hull_and_points())
@settings(derandomize=True, max_examples=200, deadline=None)
def test_remark_3_4_properties_of_g(case: tuple[Hull, np.ndarray]) -> None:
    hull, pts = case
    g, grad_g = grasp_quality(pts, hull)
    d2, grad_d2 = hull_distance_term(pts, hull)
    r2 = hull.r_max**2
    # (1) orthogonality grad g . grad d^2 = 0 (relative to the magnitudes, rounding only)
    dot = np.sum(grad_g * grad_d2, axis=1)
    mags = np.linalg.norm(grad_g, axis=1) * np.linalg.norm(grad_d2, axis=1)
    assert np.all(np.abs(dot) <= 1e-12 * (1.0 + mags))
    # (3) nonnegative, (4) bounded by r_max^2
    assert np.all(g >= 0.0) and np.all(g < r2)
    # grad g is tangential and bounded by 2 r_max (the bound used for eq. 15)
    assert np.all(np.linalg.norm(grad_g, axis=1) <= 2.0 * hull.r_max)
    # (5) g = 0 exactly at the vertices of radius r_max, and that is its minimum
    radii = np.linalg.norm(hull.vertices, axis=1)
    gv, _ = grasp_quality(hull.vertices, hull)
    far = radii == hull.r_max
    assert np.all(gv[far] == 0.0) and np.all(gv[~far] > 0.0)
    assert np.min(g) >= 0.0 == np.min(gv)
    # on the boundary, g only depends on rbar; points along an outward normal share it
    proj = hull.closest_boundary_points(pts)
    out = proj.point + 0.5 * proj.normal * hull.r_max
    g_out, _ = grasp_quality(out, hull)
    np.testing.assert_allclose(g_out, grasp_quality(proj.point, hull)[0], rtol=1e-12, atol=1e-12)
    # d^2 is the squared distance to the boundary, 0 on it
    np.testing.assert_array_equal(d2, proj.signed_distance**2)


def test_g_gradient_and_d2_gradient_by_hand() -> None:
    # rectangle edge x = 1, robot at (3, 0.25): rbar = (1, 0.25), t = (0, 1)
    g, grad_g = grasp_quality(np.array([3.0, 0.25]), RECT)
    nr = math.sqrt(1.0 + 0.0625)
    assert g == (RECT.r_max - nr) ** 2
    np.testing.assert_allclose(grad_g, [0.0, -2 * (RECT.r_max - nr) * 0.25 / nr], rtol=1e-15)
    d2, grad = hull_distance_term(np.array([3.0, 0.25]), RECT)
    assert d2 == 4.0 and grad.tolist() == [4.0, 0.0]
    # at a vertex's normal cone g is flat
    g, grad_g = grasp_quality(np.array([3.0, 3.0]), RECT)
    assert g == 0.0 and grad_g.tolist() == [0.0, 0.0]
    # disc tug (rho = 0.25): clearance 1.75, still pulled along the normal
    d2, grad = hull_distance_term(np.array([3.0, 0.25]), RECT, robot_radius=0.25)
    assert d2 == 1.75**2 and grad.tolist() == [3.5, 0.0]
    # inside the hull (and inside the disc's reach): pushed out along the outward normal
    d2, grad = hull_distance_term(np.array([0.75, 0.0]), RECT)
    assert d2 == 0.0625 and grad.tolist() == [-0.5, 0.0]  # -grad points to +x: outward
    d2, grad = hull_distance_term(np.array([1.1, 0.0]), RECT, robot_radius=0.25)
    assert d2 == pytest.approx(0.15**2) and grad[0] < 0.0  # overlapping disc: pushed out
    # exactly on the boundary: zero gradient (rho = 0), a finite normal push (rho > 0)
    d2, grad = hull_distance_term(np.array([1.0, 0.5]), RECT, robot_radius=0.1)
    assert d2 == pytest.approx(0.01) and np.all(np.isfinite(grad)) and np.all(grad < 0.0)


# ------------------------------------------------------------------------------------ beta
@given(seed=st.integers(0, 2**32 - 1), rho=st.sampled_from([0.0, 0.05, 0.3]))
@settings(derandomize=True, max_examples=200, deadline=None)
def test_beta_range_saturation_and_contact(seed: int, rho: float) -> None:
    params = FieldParams(**PAPER, robot_radius=rho)
    rng = np.random.default_rng(seed)
    x = rng.uniform(-4.0, 4.0, size=2)
    nbrs = x + rng.uniform(-2.0, 2.0, size=(8, 2))
    value, grad = beta(x, nbrs, params)
    assert 0.0 <= value <= 1.0 and np.all(np.isfinite(grad))
    # beyond ds (clearance) everything saturates: beta = 1 and no gradient
    home = x * min(1.0, (params.workspace_radius - params.ds - rho - 0.01) / np.linalg.norm(x))
    reach = params.neighbour_range * (1.0 + 1e-12)
    far = home + reach * np.array([[1.0, 0.0], [0.0, -1.0], [0.6, 0.8]])
    b1, g1 = beta(home, far, params)
    assert b1 == 1.0 and g1.tolist() == [0.0, 0.0]
    # exactly at the range, b is 1 to rounding and C1: its slope has vanished
    b2, g2 = beta(home, home + [[params.neighbour_range, 0.0]], params)
    assert b2 == 1.0 and np.all(np.abs(g2) < 1e-12)
    # contact: beta -> 0 as a neighbour's clearance -> 0, exactly 0 at contact
    u = np.array([0.6, 0.8])
    vals = [beta(home, [home + (2 * rho + eps) * u], params)[0] for eps in (1e-2, 1e-4, 1e-6)]
    assert vals[0] > vals[1] > vals[2] and vals[2] < 1e-11
    assert beta(home, [home + 2 * rho * u], params)[0] == 0.0
    # workspace wall: beta = 0 on and beyond it
    edge = (params.workspace_radius - rho) * u
    assert beta(edge, np.zeros((0, 2)), params)[0] == 0.0
    assert beta(2 * edge, np.zeros((0, 2)), params)[0] == 0.0


def test_gamma_counts_only_neighbours_within_dmin() -> None:
    params = FieldParams(**PAPER)
    x = np.array([3.0, 0.25])
    base, _ = gamma(x, np.zeros((0, 2)), RECT, params)
    near = x + [0.0, 0.1]  # d = 0.1 < dmin
    mid = x + [0.0, -0.5]  # dmin < d < ds: in beta, not in gamma
    value, grad = gamma(x, [near, mid], RECT, params)
    assert value == pytest.approx(base + 10.0 * 0.15**3, rel=1e-15)
    # -grad pushes away from `near` (which is in +y): the y-gradient grows by 3 nu (dmin - d)^2
    base_grad = gamma(x, np.zeros((0, 2)), RECT, params)[1]
    assert grad[1] == pytest.approx(base_grad[1] + 3 * 10.0 * 0.15**2, rel=1e-14)
    assert grad[0] == base_grad[0]


# ------------------------------------------------------------------------------------ params
@pytest.mark.parametrize(
    ("change", "name"),
    [
        ({"kappa": 1.0}, "kappa"),
        ({"kappa": 0.5}, "kappa"),
        ({"dmin": 0.0}, "dmin"),
        ({"dmin": 1.0}, "dmin"),  # = ds
        ({"dmin": 2.0}, "dmin"),
        ({"ds": 0.0}, "ds"),
        ({"ds": -1.0}, "ds"),
        ({"nu": 0.0}, "nu"),
        ({"k": -0.1}, "k"),
        ({"k": 0.0}, "k"),
        ({"workspace_radius": 0.0}, "workspace_radius"),
        ({"robot_radius": -0.01}, "robot_radius"),
        ({"nu": math.nan}, "nu"),
        ({"ds": math.inf}, "ds"),
        ({"kappa": True}, "kappa"),
        ({"k": "0.1"}, "k"),
    ],
)
def test_params_errors_name_the_parameter(change: dict, name: str) -> None:
    with pytest.raises(FieldParameterError) as info:
        FieldParams(**{**PAPER, **change})
    assert info.value.parameter == name
    assert str(info.value).startswith(f"{name}:")
    assert isinstance(info.value, ValueError)


def test_params_are_frozen_floats_and_validate_against_a_hull() -> None:
    params = FieldParams(ds=1, dmin=0.25, nu=10, kappa=2, k=0.1, workspace_radius=6)
    assert isinstance(params.kappa, float) and params == FieldParams(**PAPER)
    with pytest.raises(AttributeError):
        params.nu = 20.0  # type: ignore[misc]
    assert params.neighbour_range == 1.0
    assert FieldParams(**PAPER, robot_radius=0.2).neighbour_range == 1.4
    params.validate_against(RECT)  # r_max = 1.118 + ds 1 <= 6
    small = FieldParams(**{**PAPER, "workspace_radius": 3.0}, robot_radius=0.5)
    assert small.min_workspace_radius(SHIP) == 2.0 + 1.0 + 1.0
    with pytest.raises(FieldParameterError, match="need >= .* = 4.0") as info:
        small.validate_against(SHIP)
    assert info.value.parameter == "workspace_radius"


# ------------------------------------------------------------------------------------ eq. (15)
def test_nu_for_spacing_is_eq_15() -> None:
    # nu > 4 R / (3 (dmin - d)^2) with d = dmin - tolerance
    assert nu_for_spacing(0.25, 0.05, 6.0) == 4 * 6.0 / (3 * 0.05**2)
    assert nu_for_spacing(0.25, 0.25, 6.0) == pytest.approx(128.0)
    assert spacing_tolerance_for_nu(nu_for_spacing(0.25, 0.05, 6.0), 6.0) == pytest.approx(0.05)
    for bad, name in [((0.25, 0.0, 6.0), "tolerance"), ((0.25, 0.3, 6.0), "tolerance"),
                      ((0.0, 0.1, 6.0), "dmin"), ((0.25, 0.1, -1.0), "workspace_radius")]:
        with pytest.raises(FieldParameterError) as info:
            nu_for_spacing(*bad)
        assert info.value.parameter == name
    with pytest.raises(FieldParameterError) as info:
        spacing_tolerance_for_nu(0.0, 6.0)
    assert info.value.parameter == "nu"


def test_spacing_warning_says_needed_and_configured_nu() -> None:
    paper = FieldParams(**PAPER)  # nu = 10, far below the bound
    msg = spacing_warning(paper, 0.05)
    assert msg is not None
    assert "nu > 4 R / (3 tolerance^2) = 3200" in msg and "configured nu = 10" in msg
    assert "guarantees no spacing" in msg  # sqrt(24 / 30) = 0.89 > dmin
    ok = FieldParams(**{**PAPER, "nu": 3200.0 * 1.0001})
    assert spacing_warning(ok, 0.05) is None
    bound = nu_for_spacing(0.25, 0.05, 6.0)
    assert spacing_warning(FieldParams(**{**PAPER, "nu": bound}), 0.05) is not None  # strict
    partial = FieldParams(**{**PAPER, "nu": 800.0})  # guarantees dmin - 0.1
    msg = spacing_warning(partial, 0.05)
    assert msg is not None and "only guarantees spacing >= dmin - 0.1 = 0.15 m" in msg
    with pytest.raises(FieldParameterError, match="tolerance"):
        spacing_warning(paper, 0.5)
