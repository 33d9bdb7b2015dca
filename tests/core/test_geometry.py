"""Hull: validation (each reason named), and every query checked against shapely and by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from tugswarm.core.geometry import Hull, HullError

SQUARE = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]


# ------------------------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    ("vertices", "reason"),
    [
        ([(0.0, 0.0), (1.0, 0.0)], "at least 3"),
        ([[0.0, 0.0, 0.0]] * 3, "shape (K, 2)"),
        ([(-1.0, -1.0), (1.0, math.nan), (0.0, 1.0)], "finite"),
        ([(-1.0, -1.0), (1.0, math.inf), (0.0, 1.0)], "finite"),
        ([(-1.0, -1.0), (1.0, -1.0), (1.0, -1.0), (0.0, 1.0)], "coincide"),
        ([(-1.0, -1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, 1.0)], "not simple"),  # bow tie
        ([(-1.0, -1.0), (0.0, 0.0), (1.0, 1.0)], "not simple"),  # zero area: all collinear
        ([(-1.0, -1.0), (1.0, -1.0), (0.0, -0.5), (1.0, 1.0), (-1.0, 1.0)], "not convex"),
        ([(-1.0, -1.0), (0.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)], "collinear"),
        ([(1.0, 1.0), (3.0, 1.0), (3.0, 3.0), (1.0, 3.0)], "origin"),  # world coordinates
        ([(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)], "origin"),  # origin on a vertex
        ([(-1.0, 0.0), (1.0, 0.0), (1.0, 2.0), (-1.0, 2.0)], "origin"),  # origin on an edge
        ("abc", "not numbers"),
    ],
)
def test_invalid_hulls_name_the_reason(vertices: object, reason: str) -> None:
    with pytest.raises(HullError, match="invalid hull") as info:
        Hull.from_vertices(vertices)
    assert reason in info.value.reason
    assert isinstance(info.value, ValueError)


def test_constructors_reject_bad_sizes() -> None:
    with pytest.raises(HullError, match="n >= 3"):
        Hull.regular_polygon(2, 1.0)
    with pytest.raises(HullError, match="radius > 0"):
        Hull.regular_polygon(5, -1.0)
    for size in ((0.0, 1.0), (2.0, -1.0), (math.nan, 1.0)):
        with pytest.raises(HullError, match="length, width > 0"):
            Hull.rectangle(*size)


def test_clockwise_input_is_made_ccw_keeping_vertex_zero() -> None:
    cw = SQUARE[::-1]  # starts at (-1, 1), clockwise
    hull = Hull.from_vertices(cw)
    assert hull.vertices[0].tolist() == [-1.0, 1.0]
    assert shapely.LinearRing(hull.vertices).is_ccw
    assert sorted(map(tuple, hull.vertices.tolist())) == sorted(SQUARE)


def test_closing_vertex_is_dropped_and_arrays_are_read_only() -> None:
    hull = Hull.from_vertices([*SQUARE, SQUARE[0]])
    assert len(hull.vertices) == 4
    with pytest.raises(ValueError):
        hull.vertices[0, 0] = 5.0
    assert hull == Hull.from_vertices(SQUARE)
    assert hash(hull) == hash(Hull.from_vertices(SQUARE))
    assert hull != Hull.rectangle(2.0, 1.0)


def test_rectangle_and_regular_polygon_measures() -> None:
    rect = Hull.rectangle(4.0, 2.0)
    assert rect.r_max == math.sqrt(5.0)
    assert rect.area == 8.0 and rect.perimeter == 12.0
    hexagon = Hull.regular_polygon(6, 2.0, rotation_rad=0.1)
    assert hexagon.r_max == pytest.approx(2.0, rel=1e-15)
    assert hexagon.perimeter == pytest.approx(12.0, rel=1e-14)
    assert hexagon.area == pytest.approx(1.5 * math.sqrt(3.0) * 4.0, rel=1e-14)
    assert math.atan2(hexagon.vertices[0, 1], hexagon.vertices[0, 0]) == pytest.approx(0.1)
    # tangents and outward normals of a CCW polygon
    np.testing.assert_array_equal(rect.tangents[0], [1.0, 0.0])
    np.testing.assert_array_equal(rect.normals[0], [0.0, -1.0])


# ------------------------------------------------------------------------------------ hand cases
def test_closest_point_hand_cases() -> None:
    rect = Hull.rectangle(2.0, 1.0)  # x in [-1, 1], y in [-0.5, 0.5]
    edge = rect.closest_boundary_point((3.0, 0.25))
    assert edge.on_edge and edge.index == 1 and edge.tangent == (0.0, 1.0)
    assert edge.point == (1.0, 0.25) and edge.signed_distance == 2.0 and edge.normal == (1.0, 0.0)
    corner = rect.closest_boundary_point((4.0, 4.5))
    assert not corner.on_edge and corner.index == 2 and corner.tangent is None
    assert corner.point == (1.0, 0.5)  # exactly the vertex, not a + L t
    assert corner.signed_distance == 5.0 and corner.normal == (0.6, 0.8)
    inner = rect.closest_boundary_point((0.75, 0.1))  # 0.25 from the right edge, 0.4 from the top
    assert inner.on_edge and inner.index == 1 and inner.signed_distance == -0.25
    assert inner.normal == (1.0, -0.0)
    on_vertex = rect.closest_boundary_point((-1.0, -0.5))
    assert not on_vertex.on_edge and on_vertex.index == 0 and on_vertex.signed_distance == 0.0
    n = np.array(on_vertex.normal)
    np.testing.assert_allclose(n, [-math.sqrt(0.5), -math.sqrt(0.5)], rtol=1e-15)
    assert rect.contains((1.0, 0.5)) and rect.contains((0.0, 0.0)) and not rect.contains((1.0, 0.6))
    assert rect.distance((0.0, 0.0)) == 0.0 and rect.signed_distance((0.0, 0.0)) == -0.5
    assert rect.distance((0.0, 2.5)) == 2.0


# ------------------------------------------------------------------------------------ properties
@st.composite
def hulls(draw: st.DrawFn) -> Hull:
    """Random strictly convex hulls: the convex hull of random points, shifted to its centroid."""
    k = draw(st.integers(3, 9))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    scale = draw(st.floats(0.2, 20.0))
    pts = rng.normal(size=(k + 3, 2)) * scale * rng.uniform(0.2, 1.0, size=2)
    poly = shapely.MultiPoint(pts).convex_hull
    if not isinstance(poly, shapely.Polygon) or poly.area < 1e-3 * scale * scale:
        return Hull.regular_polygon(k, scale, rotation_rad=rng.uniform(0, 2 * np.pi))
    c = np.array(poly.centroid.coords[0])
    ring = np.array(poly.exterior.coords)[:-1] - c
    try:
        return Hull.from_vertices(ring)
    except HullError:  # a nearly collinear triple: fine to skip, validation is tested above
        return Hull.regular_polygon(k, scale)


@given(hull=hulls(), seed=st.integers(0, 2**32 - 1))
@settings(derandomize=True, max_examples=100, deadline=None)
def test_queries_agree_with_shapely(hull: Hull, seed: int) -> None:
    rng = np.random.default_rng(seed)
    poly = hull.to_shapely()
    pts = rng.uniform(-2.0, 2.0, size=(40, 2)) * hull.r_max
    proj = hull.closest_boundary_points(pts)
    sd, q = proj.signed_distance, proj.point
    tol = 1e-12 * hull.r_max
    # one-point and batch forms: same arithmetic, so bit for bit
    for n, p in enumerate(pts):
        one = hull.closest_boundary_point(p)
        assert one.point == tuple(q[n]) and one.on_edge == proj.on_edge[n]
        assert one.index == proj.index[n] and one.signed_distance == sd[n]
        assert one.normal == tuple(proj.normal[n])
        assert one.tangent == (tuple(proj.tangent[n]) if one.on_edge else None)
    # distances and inside test against shapely (vectorised)
    shp = shapely.points(pts)
    np.testing.assert_allclose(np.abs(sd), shapely.distance(shp, poly.exterior), rtol=0, atol=tol)
    np.testing.assert_allclose(hull.distance(pts), shapely.distance(shp, poly), rtol=0, atol=tol)
    clear = np.abs(sd) > tol
    np.testing.assert_array_equal(hull.contains(pts)[clear], shapely.covers(poly, shp)[clear])
    np.testing.assert_array_equal(hull.contains(pts)[clear], (sd < 0.0)[clear])
    # rbar is on the boundary, at distance |sd|, with a unit outward normal
    assert np.all(shapely.distance(shapely.points(q), poly.exterior) <= tol)
    np.testing.assert_allclose(np.linalg.norm(pts - q, axis=1), np.abs(sd), rtol=0, atol=tol)
    np.testing.assert_allclose(np.linalg.norm(proj.normal, axis=1), 1.0, rtol=0, atol=1e-12)
    e, v = proj.on_edge, proj.index
    t = proj.tangent[e]
    np.testing.assert_array_equal(t, hull.tangents[v[e]])
    np.testing.assert_array_equal(proj.normal[e], hull.normals[v[e]])
    s = np.sum((q[e] - hull.vertices[v[e]]) * t, axis=1)
    assert np.all((s > 0.0) & (s < hull.edge_lengths[v[e]] + tol))
    # p - rbar is normal to the edge (the geometry behind Remark 3.4's orthogonality)
    assert np.all(np.abs(np.sum((pts[e] - q[e]) * t, axis=1)) <= tol)
    np.testing.assert_array_equal(q[~e], hull.vertices[v[~e]])  # exactly the vertex
    np.testing.assert_array_equal(proj.tangent[~e], 0.0)
    # either-form helpers
    np.testing.assert_array_equal(hull.contains(pts[:5]), [hull.contains(p) for p in pts[:5]])
    np.testing.assert_array_equal(hull.signed_distance(pts), sd)
    np.testing.assert_array_equal(hull.distance(pts), np.maximum(sd, 0.0))
    np.testing.assert_array_equal(hull.outward_normal(pts), proj.normal)
    np.testing.assert_array_equal(hull.outward_normal(pts[0]), proj.normal[0])


@given(hull=hulls(), seed=st.integers(0, 2**32 - 1))
@settings(derandomize=True, max_examples=60, deadline=None)
def test_outward_normal_is_the_gradient_of_signed_distance(hull: Hull, seed: int) -> None:
    rng = np.random.default_rng(seed)
    h = 1e-7 * hull.r_max
    for p in rng.uniform(-2.0, 2.0, size=(10, 2)) * hull.r_max:
        here = hull.closest_boundary_point(p)
        ring = p + 1e-4 * hull.r_max * np.array([[1, 0], [-1, 0], [0, 1], [0, -1]])
        if any(  # skip points near a feature change (kinks of sd: medial axis, cone borders)
            (b.on_edge, b.index) != (here.on_edge, here.index)
            for b in map(hull.closest_boundary_point, ring)
        ) or abs(here.signed_distance) < 1e-3 * hull.r_max:
            continue
        fd = [
            (hull.signed_distance(p + h * e) - hull.signed_distance(p - h * e)) / (2 * h)
            for e in np.eye(2)
        ]
        np.testing.assert_allclose(fd, hull.outward_normal(p), atol=1e-6)


def test_r_max_is_the_largest_vertex_radius_and_measures_match_shapely() -> None:
    v = [(2.0, 0.0), (0.5, 0.75), (-1.5, 0.75), (-1.5, -0.75), (0.5, -0.75)]
    hull = Hull.from_vertices(v)
    assert hull.r_max == 2.0
    poly = shapely.Polygon(v)
    assert hull.area == pytest.approx(poly.area, rel=1e-15)
    assert hull.perimeter == pytest.approx(poly.length, rel=1e-15)
