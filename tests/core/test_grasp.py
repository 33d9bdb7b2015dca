"""Grasp metrics and the central optimum, checked by hand and against brute-force enumeration."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tugswarm.core.grasp import (
    max_transfer,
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
