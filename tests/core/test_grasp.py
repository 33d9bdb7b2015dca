"""Grasp metrics and the central optimum, checked by hand and against brute-force enumeration."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tugswarm.core.geometry import Hull
from tugswarm.core.grasp import (
    max_transfer,
    offset_vertices,
    optimal_grasp,
    optimal_grasp_vertices,
    perimeter_points,
    select_on_candidates,
    smooth_max_transfer,
)

RECT = np.array([[1.0, -0.5], [1.0, 0.5], [-1.0, 0.5], [-1.0, -0.5]])
HEXAGON = np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 6, endpoint=False)]) * 1.2
# convex, all interior angles >= 90 degrees, origin off-centre
PENTAGON = np.array([[1.4, -0.6], [1.6, 0.4], [0.2, 1.1], [-1.3, 0.5], [-1.0, -0.8]])
# a pointed (ship-like) hull with a 2 x 26.6 degree bow: the contiguity assumption can fail here
SHIP = np.array([[2.0, 0.0], [0.5, 0.75], [-1.5, 0.75], [-1.5, -0.75], [0.5, -0.75]])


def _perimeter(v: np.ndarray) -> float:
    return float(np.hypot(*(np.roll(v, -1, 0) - v).T).sum())


def _brute(points: np.ndarray, n: int, dmin: float) -> float:
    values = np.hypot(points[:, 0], points[:, 1])
    dist = np.hypot(*(points[:, None] - points[None]).transpose(2, 0, 1))
    combos = np.array(list(itertools.combinations(range(len(points)), n)), dtype=np.intp)
    ok = np.ones(len(combos), dtype=bool)
    for a, b in itertools.combinations(range(n), 2):
        ok &= dist[combos[:, a], combos[:, b]] >= dmin - 1e-12
    if not ok.any():
        return -np.inf
    return float(values[combos[ok]].sum(axis=1).max())


def test_max_transfer_hand_example() -> None:
    positions = np.array([[3.0, 4.0], [1.0, 0.0], [0.0, -2.0], [10.0, 10.0]])
    in_contact = np.array([True, True, True, False])
    assert max_transfer(positions, in_contact) == pytest.approx(5.0 + 1.0 + 2.0)
    batch = np.stack([positions, positions])
    mask = np.stack([in_contact, np.zeros(4, dtype=bool)])
    np.testing.assert_allclose(max_transfer(batch, mask), [8.0, 0.0])


def test_smooth_form_sums_all_projections() -> None:
    rbar = np.array([[1.0, 0.5], [1.0, 0.0]])
    assert smooth_max_transfer(rbar) == pytest.approx(np.hypot(1.0, 0.5) + 1.0)


def test_perimeter_parametrisation_walks_the_edges() -> None:
    np.testing.assert_allclose(perimeter_points(RECT, [0.0, 0.5, 1.0, 2.0, 6.0, 6.5]),
                               [[1, -0.5], [1, 0], [1, 0.5], [0, 0.5], [1, -0.5], [1, 0]])


@pytest.mark.parametrize("vertices", [RECT, HEXAGON, PENTAGON], ids=["rect", "hexagon", "pentagon"])
@pytest.mark.parametrize("n", [2, 3, 4])
def test_candidate_selection_equals_brute_force(vertices: np.ndarray, n: int) -> None:
    """On a fixed candidate set the dynamic programme (all cycle cuts) is exact for obtuse hulls."""
    rng = np.random.default_rng(100 + n)
    total = _perimeter(vertices)
    for dmin in (0.2, 0.7, 1.5):
        s = np.sort(rng.uniform(0, total, 30))
        points = perimeter_points(vertices, s)
        expected = _brute(points, n, dmin)
        found = select_on_candidates(points, dmin, n)
        if not np.isfinite(expected):
            assert found is None
            continue
        assert found is not None
        assert found[0] == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("vertices", [RECT, HEXAGON, PENTAGON, SHIP], ids=["rect", "hexagon", "pentagon", "ship"])
@pytest.mark.parametrize(("n", "dmin"), [(2, 0.9), (3, 0.5), (3, 1.4), (4, 0.8)])
def test_continuous_optimum_is_sandwiched_by_grid_brute_force(vertices: np.ndarray, n: int, dmin: float) -> None:
    """brute(dmin) on a grid <= optimum <= brute(dmin - 2h) + n h, h the grid step (|d|p|/ds| <= 1)."""
    total = _perimeter(vertices)
    m = 50 if n == 4 else 100
    h = total / m
    grid = np.concatenate([perimeter_points(vertices, np.arange(m) * h)])
    opt = optimal_grasp_vertices(vertices, n, dmin)
    assert opt.min_spacing_m >= dmin - 1e-9
    lower = _brute(grid, n, dmin)
    upper = _brute(grid, n, dmin - 2 * h) + n * h
    assert lower - 1e-9 <= opt.q <= upper + 1e-9
    assert opt.q == pytest.approx(np.hypot(*opt.positions.T).sum())


def test_rectangle_optimum_fills_the_short_edges_first() -> None:
    """20 points 0.25 apart on a 2 x 1 rectangle: both short edges full, the rest next to the corners."""
    opt = optimal_grasp_vertices(RECT, 20, 0.25)
    assert opt.exact
    assert opt.min_spacing_m == pytest.approx(0.25)
    on_short = np.isclose(np.abs(opt.positions[:, 0]), 1.0)
    assert on_short.sum() == 10
    # by hand: short edges 2 * (2 sqrt(1.25) + 2 sqrt(1.0625) + 1), long edges at |x| = .75 (4), .5 (4), .25 (2)
    by_hand = 2 * (2 * np.sqrt(1.25) + 2 * np.sqrt(1.0625) + 1) + 4 * np.sqrt(0.8125) + 4 * np.sqrt(0.5) + 2 * np.sqrt(0.3125)
    assert opt.q == pytest.approx(by_hand)


def test_single_robot_takes_the_farthest_vertex() -> None:
    opt = optimal_grasp_vertices(PENTAGON, 1, 0.3)
    assert opt.q == pytest.approx(np.hypot(*PENTAGON.T).max())


def test_pointed_hull_placement_is_feasible() -> None:
    opt = optimal_grasp_vertices(SHIP, 12, 0.4)
    d = np.hypot(*(opt.positions[:, None] - opt.positions[None]).transpose(2, 0, 1)) + np.eye(12) * 9
    assert d.min() >= 0.4 - 1e-9


def test_too_many_robots_is_an_error_naming_robots() -> None:
    with pytest.raises(ValueError, match="robots"):
        optimal_grasp_vertices(RECT, 30, 0.25)


# --- disc robots: centres on the offset curve, centre spacing dmin + 2 rho ---------------------------------

BARGE = np.array([[1.1, -0.4], [1.1, 0.4], [-1.1, 0.4], [-1.1, -0.4]])  # configs/scenarios/fleet6.toml


def _chord_sag(radius: float, step_rad: float = np.pi / 16) -> float:
    return radius * (1.0 - np.cos(step_rad / 2))


def test_zero_radius_is_the_point_optimum_exactly() -> None:
    """robot_radius = 0 is the original computation (the Fig. 6 reproduction's q* = 18.147253969577314)."""
    hull = Hull.from_vertices(RECT)
    a, ref = optimal_grasp(hull, 20, 0.25, robot_radius=0.0), optimal_grasp_vertices(hull.vertices, 20, 0.25)
    assert a.q == ref.q == 18.147253969577314
    np.testing.assert_array_equal(a.positions, ref.positions)
    hull = Hull.from_vertices(PENTAGON)
    assert optimal_grasp(hull, 5, 0.5).q == optimal_grasp_vertices(hull.vertices, 5, 0.5).q
    np.testing.assert_array_equal(offset_vertices(RECT, 0.0), RECT)


@pytest.mark.parametrize("vertices", [RECT, PENTAGON, SHIP, BARGE[::-1]], ids=["rect", "pentagon", "ship", "cw-barge"])
def test_offset_curve_is_the_dilated_hull(vertices: np.ndarray) -> None:
    """Vertices exactly ``rho`` from the hull, chord midpoints at most the sag inside, convex, counter-clockwise."""
    rho = 0.3
    hull = Hull.from_vertices(vertices)
    off = offset_vertices(vertices, rho)
    np.testing.assert_allclose(hull.distance(off), rho, atol=1e-12)
    mid = 0.5 * (off + np.roll(off, -1, axis=0))
    d = hull.distance(mid)
    assert (d <= rho + 1e-12).all() and (d >= rho - _chord_sag(rho) - 1e-12).all()
    e = np.roll(off, -1, axis=0) - off
    keep = np.hypot(*e.T) > 1e-12
    e = e[keep]
    assert (e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0] > -1e-12).all()
    assert _perimeter(off) == pytest.approx(hull.perimeter + 2 * np.pi * rho, rel=1e-3)


@pytest.mark.parametrize(("vertices", "n", "dmin", "rho"), [
    (RECT, 3, 0.5, 0.25), (RECT, 2, 0.9, 0.5), (PENTAGON, 3, 0.6, 0.3), (HEXAGON, 4, 0.4, 0.2),
    (BARGE, 4, 0.2, 0.25), (SHIP, 3, 0.5, 0.2),
], ids=["rect3", "rect2", "pentagon3", "hexagon4", "barge4", "ship3"])
def test_disc_optimum_is_sandwiched_by_brute_force_on_the_true_offset_curve(
        vertices: np.ndarray, n: int, dmin: float, rho: float) -> None:
    """Grid brute force on the (finely resolved) offset curve brackets the chorded optimum.

    Lower: a grid placement ``D + 2 sag`` apart, each arc point moved in along its radius onto a chord (at most
    ``sag``), is feasible for the chorded curve. Upper: the optimum moved out onto the arcs (``sag``) and onto
    the nearest grid point (``h``) is ``D - 2 sag - 2h`` apart. ``D = dmin + 2 rho``.
    """
    hull = Hull.from_vertices(vertices)
    opt = optimal_grasp(hull, n, dmin, robot_radius=rho)
    spacing = dmin + 2 * rho
    assert opt.min_spacing_m >= spacing - 1e-9
    sag = _chord_sag(rho) + _chord_sag(rho, 1e-3)
    assert (hull.distance(opt.positions) >= rho - sag - 1e-12).all()
    assert (hull.distance(opt.positions) <= rho + 1e-12).all()
    fine = offset_vertices(vertices, rho, arc_step_rad=1e-3)  # the true curve to within 1e-7 rho
    m = 50 if n == 4 else 100
    h = _perimeter(fine) / m
    grid = perimeter_points(fine, np.arange(m) * h)
    lower = _brute(grid, n, spacing + 2 * sag) - n * sag
    upper = _brute(grid, n, spacing - 2 * sag - 2 * h) + n * (sag + h)
    assert lower - 1e-9 <= opt.q <= upper + 1e-9


@pytest.mark.parametrize(("n", "dmin", "rho"), [(3, 0.5, 0.25), (4, 0.2, 0.25)])
def test_dynamic_programme_is_exact_on_the_chorded_curve(n: int, dmin: float, rho: float) -> None:
    """The chorded curve has many 169-degree vertices; the programme is still bracketed by a grid on it."""
    off = offset_vertices(BARGE, rho)
    opt = optimal_grasp_vertices(off, n, dmin + 2 * rho)
    assert opt.exact
    m = 60 if n == 4 else 120
    h = _perimeter(off) / m
    grid = perimeter_points(off, np.arange(m) * h)
    assert _brute(grid, n, dmin + 2 * rho) - 1e-9 <= opt.q <= _brute(grid, n, dmin + 2 * rho - 2 * h) + n * h + 1e-9


@pytest.mark.parametrize("roll", [0, 1, 2, 3])
def test_disc_reference_is_what_the_swarm_can_reach(roll: int) -> None:
    """fleet6: 6 tugs of radius 0.25 around the 2.2 x 0.8 barge, clearance 0.2 (any vertex numbering).

    A feasible disc placement by hand: centres at the middles of the short sides, ``(+-1.35, 0)``, and four on
    the long sides ``(+-x, +-0.65)`` tight against them. The point optimum (0.2 apart on the hull itself, the
    old reference) is below it; the disc optimum is above it. Without the chain slide the programme misses it
    for half the numberings (a tight chain round each end that contains no vertex).
    """
    hull = Hull.from_vertices(np.roll(BARGE, roll, axis=0))
    rho, dmin = 0.25, 0.2
    x = 1.35 - np.sqrt((dmin + 2 * rho) ** 2 - 0.65**2)
    feasible = np.array([[1.35, 0.0], [-1.35, 0.0], [x, 0.65], [-x, 0.65], [x, -0.65], [-x, -0.65]])
    d = np.hypot(*(feasible[:, None] - feasible[None]).transpose(2, 0, 1)) + np.eye(6) * 9
    assert d.min() >= dmin + 2 * rho - 1e-12
    assert (hull.distance(feasible) >= rho - 1e-12).all()
    q_feasible = np.hypot(*feasible.T).sum()
    disc = optimal_grasp(hull, 6, dmin, robot_radius=rho)
    assert optimal_grasp(hull, 6, dmin).q < q_feasible <= disc.q
    assert disc.q == pytest.approx(7.7786827775, abs=1e-9)
    assert disc.exact and disc.min_spacing_m >= dmin + 2 * rho - 1e-12


def test_negative_radius_is_an_error_naming_robot_radius() -> None:
    with pytest.raises(ValueError, match="robot_radius"):
        optimal_grasp(Hull.from_vertices(RECT), 4, 0.25, robot_radius=-0.1)
