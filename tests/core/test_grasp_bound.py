"""The time-to-grasp lower bound (tugswarm.core.grasp_bound): hand cases, its lemmas, and brute force."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from tugswarm.core.geometry import Hull
from tugswarm.core.grasp_bound import (
    counting_feasible,
    geodesic_lengths,
    ghost_upper_bound,
    greedy_placement,
    inscribed_offset_polygon,
    offset_curve,
    time_lower_bound,
)

SQUARE = Hull.rectangle(2.0, 2.0)
SHIP = Hull.from_vertices([[-1.136552, -0.4192], [0.749848, -0.4192], [1.483448, 0.0], [0.749848, 0.4192],
                           [-1.136552, 0.4192]])


def _dijkstra(start: np.ndarray, target: np.ndarray, polygon: np.ndarray) -> float:
    """Shortest path on the visibility graph, visibility by shapely (segment vs the slightly shrunk polygon)."""
    inner = shapely.Polygon(polygon).buffer(-1e-9)
    nodes = [np.asarray(start, float), np.asarray(target, float), *polygon]
    best = [math.inf] * len(nodes)
    best[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        d, i = heapq.heappop(heap)
        if d > best[i]:
            continue
        for j in range(len(nodes)):
            if j == i or inner.intersects(shapely.LineString([nodes[i], nodes[j]])):
                continue
            nd = d + float(np.hypot(*(nodes[j] - nodes[i])))
            if nd < best[j] - 1e-15:
                best[j] = nd
                heapq.heappush(heap, (nd, j))
    return best[1]


def test_geodesic_by_hand_round_a_square() -> None:
    g = geodesic_lengths([0.0, 2.0], [[0.0, -1.0], [0.0, 1.0], [2.0, 0.0], [0.0, -1.5]], SQUARE.vertices)
    # over the corner (1, 1), down the side, in to the bottom midpoint; visible; grazing a corner
    assert g[0] == pytest.approx(math.sqrt(2.0) + 2.0 + 1.0)
    assert g[1] == pytest.approx(1.0)
    assert g[2] == pytest.approx(math.sqrt(8.0))
    assert g[3] == pytest.approx(math.sqrt(2.0) + 2.0 + math.hypot(1.0, 0.5))


@settings(derandomize=True, max_examples=40, deadline=None)
@given(st.floats(0.0, 2 * math.pi), st.floats(1.7, 4.0), st.sampled_from(["square", "ship", "discs"]))
def test_geodesic_matches_visibility_graph_dijkstra(angle: float, radius: float, shape: str) -> None:
    hull = SQUARE if shape == "square" else SHIP
    poly = inscribed_offset_polygon(hull, 0.25 if shape == "discs" else 0.0, 4)
    start = np.array([radius * math.cos(angle), radius * math.sin(angle)])
    targets, _, _ = offset_curve(hull, 0.3 if shape == "discs" else 0.02, 0.37)
    g = geodesic_lengths(start, targets, poly)
    for t, value in zip(targets[::3], g[::3]):
        assert value == pytest.approx(_dijkstra(start, t, poly), abs=1e-9)


def test_offset_curve_length_and_distance() -> None:
    pts, spacing, length = offset_curve(SHIP, 0.3, 0.01)
    assert length == pytest.approx(SHIP.perimeter + 2 * math.pi * 0.3)
    assert spacing <= 0.01
    assert np.allclose(SHIP.distance(pts), 0.3)
    steps = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    assert steps.max() <= spacing + 1e-12  # consecutive samples one arc-length step apart (chord <= arc)


def test_circumscribed_and_inscribed_polygons_bracket_the_grown_hull() -> None:
    """Inner: its vertices are within rho of the hull (so their convex hull is inside K_rho). Outer: its whole
    boundary is at least rho from the hull (so, convex round the hull, it contains K_rho)."""
    inner = inscribed_offset_polygon(SHIP, 0.25, 8)
    assert np.all(SHIP.distance(inner) <= 0.25 + 1e-12)
    outer = inscribed_offset_polygon(SHIP, 0.25, 8, circumscribed=True)
    f = np.linspace(0.0, 1.0, 200)[:, None, None]
    edges = (outer[None] + f * (np.roll(outer, -1, axis=0) - outer)[None]).reshape(-1, 2)
    assert np.all(SHIP.distance(edges) >= 0.25 - 1e-12)
    assert shapely.Polygon(outer).contains(SHIP.to_shapely())


@settings(derandomize=True, max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=2, max_size=2),
       st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_outer_points_lose_at_most_the_band_width(xy: list, u: float, w: float) -> None:
    """The lemma: o = pi(p) + R n keeps |o_i - o_j|^2 >= |p_i - p_j|^2 - (d_i - d_j)^2 for d <= R."""
    rho, tol = 0.1, 0.05
    band = []
    for (x, y), f in zip(xy, (u, w)):
        proj = SHIP.closest_boundary_point((x, y))
        q = np.array(proj.point)
        n = np.array([x, y]) - q
        assume(SHIP.signed_distance((x, y)) > 1e-6)  # outside: x - pi(x) is an outward normal there
        n /= np.hypot(*n)
        band.append((q, n, rho + f * tol))
    (q1, n1, d1), (q2, n2, d2) = band
    p1, p2 = q1 + d1 * n1, q2 + d2 * n2
    o1, o2 = q1 + (rho + tol) * n1, q2 + (rho + tol) * n2
    assert np.sum((o1 - o2) ** 2) >= np.sum((p1 - p2) ** 2) - (d1 - d2) ** 2 - 1e-12


def test_counting_by_hand() -> None:
    # three robots that can only land in one 0.3 m window: 0.3 / 0.2 -> at most 2
    start = np.array([1.0, 1.0, 1.0])
    assert not counting_feasible(start, np.array([0.3, 0.3, 0.3]), 8.0, 0.2)
    assert counting_feasible(start, np.array([0.4, 0.4, 0.4]), 8.0, 0.2)
    # windows that wrap round the curve's origin count too
    assert not counting_feasible(np.array([7.9, 7.9, 7.9]), np.array([0.3, 0.3, 0.3]), 8.0, 0.2)
    # the whole curve holds floor(P / L) at most, however large the arcs
    assert not counting_feasible(np.zeros(41), np.full(41, 8.0), 8.0, 0.2)
    assert not counting_feasible(np.zeros(2), np.array([-1.0, 1.0]), 8.0, 0.2)  # a robot that reaches nothing


def _bound(hull: Hull, starts: np.ndarray, **kw: float) -> float:
    args = dict(robot_radius_m=0.0, capture_tolerance_m=0.0, centre_spacing_m=0.2, vmax_mps=1.0)
    args.update(kw)
    return time_lower_bound(hull, starts, **args).t_lb_s


@pytest.mark.parametrize("n", [1, 2, 4, 7, 11])
def test_one_start_point_needs_an_arc_that_grows_with_the_fleet(n: int) -> None:
    """N robots at one point 0.5 above the top edge's middle: they need a stretch of (N - 1) L on that edge,
    so the last one lands (N - 1) L / 2 along it: T = sqrt(0.5^2 + ((N - 1) 0.1)^2) / vmax (tol 0)."""
    exact = math.hypot(0.5, (n - 1) * 0.1) / 0.5
    t = _bound(SQUARE, np.tile([0.0, 1.5], (n, 1)), vmax_mps=0.5)
    assert exact - 2 * 2e-3 / 0.5 <= t <= exact + 1e-9


def test_the_bound_grows_with_the_fleet_at_one_start() -> None:
    times = [_bound(SQUARE, np.tile([0.0, 1.5], (n, 1))) for n in (1, 3, 6, 12, 20)]
    assert all(b > a for a, b in zip(times, times[1:]))
    assert times[0] == pytest.approx(0.5)


def test_straight_line_bound_is_exact_when_robots_face_their_own_edges() -> None:
    starts = np.array([[0.0, 1.7], [1.5, 0.0], [0.0, -2.0], [-1.4, 0.0]])
    b = time_lower_bound(SQUARE, starts, robot_radius_m=0.0, capture_tolerance_m=0.02, centre_spacing_m=0.2,
                         vmax_mps=0.3)
    assert b.t_lb_s == pytest.approx((1.0 - 0.02) / 0.3)
    assert b.t_lb_s == b.straight_line_s and b.counting_s == 0.0


@settings(derandomize=True, max_examples=25, deadline=None)
@given(st.integers(2, 14), st.integers(0, 2**31 - 1), st.sampled_from([0.0, 0.2]))
def test_lower_bound_between_straight_line_and_a_ghost_placement(n: int, seed: int, rho: float) -> None:
    """Never below the straight-line bound; never above a placement that exists (ghost robots)."""
    rng = np.random.default_rng(seed)
    ang = rng.uniform(0, 2 * np.pi, n)
    if rng.uniform() < 0.5:
        ang = ang * 0.1  # a bunch on one side: the counting binds
    r = rng.uniform(1.8, 2.5, n)
    starts = np.column_stack((r * np.cos(ang), r * np.sin(ang)))
    kw = dict(robot_radius_m=rho, capture_tolerance_m=0.03, centre_spacing_m=0.2 + 2 * rho, vmax_mps=0.3)
    b = time_lower_bound(SHIP, starts, **kw)
    assert b.t_lb_s >= b.straight_line_s
    ghost = ghost_upper_bound(SHIP, starts, lower_s=b.straight_line_s, **kw)
    assert b.t_lb_s <= ghost + 1e-9


def test_greedy_placement_is_a_valid_witness() -> None:
    pts, _, _ = offset_curve(SQUARE, 0.02, 0.01)
    reach = np.zeros((5, len(pts)), dtype=bool)
    top = np.flatnonzero((pts[:, 1] > 1.0) & (np.abs(pts[:, 0]) < 0.45))
    reach[:, top] = True
    out = greedy_placement(reach, pts, 0.2)
    assert out is not None and reach[np.arange(5), out].all()
    p = pts[out]
    d = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1)) + np.eye(5)
    assert d.min() >= 0.2 - 1e-9
    assert greedy_placement(reach, pts, 0.3) is None  # 5 x 0.3 does not fit in 0.9 m
