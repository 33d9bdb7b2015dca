"""Arc geometry of a convex hull for the ``capture`` law: perimeter coordinates, blocked arcs, visibility.

The arc coordinate ``s`` runs counter-clockwise along the hull boundary from vertex 0 (edge ``k`` spans
``[start_k, start_k + length_k)``). All functions are vectorised over points. Pure: numpy only.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from tugswarm.core.geometry import Hull

__all__ = ["END_SLACK_M", "KEEP_EPS_S", "VALUE_TIE", "HullView", "arc_coordinates", "hull_view", "blocked_half_widths",
           "boundary_at", "edge_starts", "hop_over_arcs", "sees_blockers"]

END_SLACK_M = 1e-9
"""The relay (``law_capture_relay.py``): an announced point within this of the end of a blocked arc the
listener sees counts as free (it is that end, computed by another robot: round-off)."""
KEEP_EPS_S = 1e-9
"""The relay's kept point (``relay_keep``) expires once it was last heard ``relay_keep_s - KEEP_EPS_S`` or
more ago, so that the rounding of ``t = step x dt`` does not decide whether it lasts one step more."""
VALUE_TIE = 1e-9
"""``|rbar|`` [m] within which two points count as equally valuable (``relay_pick = "value"``): a rectangle's
mirror points differ by a rounding step."""


def edge_starts(hull: Hull) -> NDArray[np.float64]:
    """(K,) arc coordinate of each vertex (the start of the edge leaving it) [m]."""
    return np.concatenate(([0.0], np.cumsum(hull.edge_lengths)[:-1]))


class HullView(NamedTuple):
    """Each robot's place relative to the hull: what the capture law's plan and its relay start from."""

    proj: Any
    """The closest boundary points (``Hull.closest_boundary_points``)."""
    sd: NDArray[np.float64]
    """Signed distance of the centre to the hull [m]."""
    clearance: NDArray[np.float64]
    """``sd - robot_radius`` [m]."""
    s: NDArray[np.float64]
    edge: NDArray[np.int64]
    offset: NDArray[np.float64]
    """Arc coordinate of the projection, its edge and the offset along that edge (:func:`arc_coordinates`)."""
    ahead: NDArray[np.float64]
    behind: NDArray[np.float64]
    """Half widths of the arc a robot landed there would block (:func:`blocked_half_widths`)."""


def hull_view(hull: Hull, points: NDArray[np.float64], robot_radius: float, landing: float) -> HullView:
    """:class:`HullView` of (M, 2) ``points`` for a landing spacing ``landing`` [m]."""
    proj = hull.closest_boundary_points(points)
    sd = proj.signed_distance
    s, edge, offset = arc_coordinates(hull, proj.point, proj.on_edge, proj.index)
    ahead, behind = blocked_half_widths(hull, edge, offset, proj.point, landing)
    return HullView(proj, sd, sd - robot_radius, s, edge, offset, ahead, behind)


def arc_coordinates(hull: Hull, point: NDArray[np.float64], on_edge: NDArray[np.bool_],
                    index: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """``(s, edge, offset)`` of boundary points given as a :class:`~tugswarm.core.geometry.BoundaryProjection`'s
    ``point``, ``on_edge`` and ``index``. A vertex is reported on the edge that leaves it (offset 0)."""
    k = np.asarray(index, dtype=np.int64)
    v = hull.vertices[k]
    t = hull.tangents[k]
    offset = np.where(on_edge, (point[:, 0] - v[:, 0]) * t[:, 0] + (point[:, 1] - v[:, 1]) * t[:, 1], 0.0)
    offset = np.clip(offset, 0.0, hull.edge_lengths[k])
    return edge_starts(hull)[k] + offset, k, offset


def boundary_at(hull: Hull, s: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """``(point, edge, offset)`` of the boundary at arc coordinates ``s`` (wrapped modulo the perimeter)."""
    starts = edge_starts(hull)
    s = np.mod(np.asarray(s, dtype=float), hull.perimeter)
    k = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(starts) - 1)
    offset = np.minimum(s - starts[k], hull.edge_lengths[k])
    return hull.vertices[k] + offset[:, None] * hull.tangents[k], k, offset


def blocked_half_widths(hull: Hull, edge: NDArray[np.int64], offset: NDArray[np.float64],
                        point: NDArray[np.float64], radius: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Arc lengths ``(ahead, behind)`` from boundary points to the first boundary point at Euclidean ``radius``.

    Counter-clockwise (``ahead``) and clockwise (``behind``): the boundary points closer than ``radius`` to
    ``point`` form the open arc ``(s - behind, s + ahead)``. Walks edge by edge: along a convex curve the
    distance to one of its points grows up to the far side, and ``radius`` is small against the hull.
    """
    kk = len(hull.vertices)
    lengths = hull.edge_lengths
    out = []
    for direction in (1, -1):
        rem = lengths[edge] - offset if direction > 0 else offset.copy()
        width = np.where(rem >= radius, radius, np.nan)
        k = edge.copy()
        for _ in range(kk):
            todo = np.isnan(width)
            if not todo.any():
                break
            k = np.where(todo, (k + direction) % kk, k)
            # the next edge, walked from its end nearest to the point: a + tau d, tau >= 0
            a = hull.vertices[k] if direction > 0 else hull.vertices[(k + 1) % kk]
            d = hull.tangents[k] * direction
            wx, wy = a[:, 0] - point[:, 0], a[:, 1] - point[:, 1]
            wd = wx * d[:, 0] + wy * d[:, 1]
            disc = wd * wd - (wx * wx + wy * wy) + radius * radius
            tau = -wd + np.sqrt(np.maximum(disc, 0.0))
            hit = todo & (disc >= 0.0) & (tau <= lengths[k])
            width = np.where(hit, rem + np.maximum(tau, 0.0), width)
            rem = np.where(todo & ~hit, rem + lengths[k], rem)
        out.append(np.where(np.isnan(width), rem, width))
    return out[0], out[1]


def sees_blockers(hull: Hull, normal: NDArray[np.float64], sd: NDArray[np.float64],
                  s: NDArray[np.float64], x: NDArray[np.float64], direction: int, radius: float,
                  robot_radius: float, height: float, reach: float) -> NDArray[np.bool_]:
    """True where a robot is sure to see every robot that could block the boundary point ``s + x``.

    Args:
        hull: the hull.
        normal: (M, 2) the robots' outward normals at their projections; ``sd`` (M,) their signed distances
            to the hull; ``s`` (M,) the arc coordinates of their projections.
        x: (M,) arc offset of the point, on the side ``direction`` (+1 counter-clockwise, -1 clockwise).
        radius: blocking radius ``D`` (a robot blocks the boundary points within ``D`` of its projection).
        robot_radius: ``rho``; ``height``: largest hull clearance of a potential blocker above ``rho``.
        reach: sensing range, centre to centre.

    A blocker's projection lies in the blocked arc around the point, so at most ``X = |x| + extent`` of
    arc away, and its centre ``h`` in ``[rho, rho + height]`` above the hull. Unrolling the offset curve
    through the robot (length ``X + sd Theta`` to above the blocker, ``Theta`` the turning of the outward
    normal on the way) bounds the distance: ``d <= sqrt((X + sd Theta)^2 + (sd - h)^2)``
    (tests/core/test_law_capture.py checks the bound on random convex hulls). Around a corner the turning
    term is loose; the chord through the first vertex ahead is a second bound (:func:`_within_via_vertex`),
    and a point is verified when either holds. Both only shrink while the robot travels along its lane
    towards the point (the vertex bound may grow by at most ``rho + height`` when the robot passes a vertex
    and the far end lies beyond the next one), so a verified point stays verified. The near end of the
    blocked arc, which may reach back past the robot's own projection, is bounded from the point itself,
    always (not only once the robot is that close): that check does not change along the way either.
    """
    point, edge, offset = boundary_at(hull, s + x)
    ahead, behind = blocked_half_widths(hull, edge, offset, point, radius)
    far, near = (ahead, behind) if direction > 0 else (behind, ahead)
    ok = _within(hull, normal, sd, s, np.abs(x) + far, direction, robot_radius, height, reach)
    ok |= _within_via_vertex(hull, normal, sd, s, np.abs(x) + far, direction, robot_radius, height, reach)
    # the blocked arc may also reach back past the robot's own projection. Its blockers there lie between
    # the robot and the far side of the point, so bound them as seen from the point itself (the turning from
    # the point covers the robot's): the same bound all along the robot's way to the point
    # This check is made whether or not the arc reaches back that far yet: were it switched on only once the
    # robot comes within `near` of the point, a point verified from further away could be lost on the way
    # (seen at the ship's bow: a robot shuttled between two positions 15 mm apart for 60 s).
    n_point = hull.normals[edge]
    back = (_within(hull, n_point, sd, s + x, near, -direction, robot_radius, height, reach)
            | _within_via_vertex(hull, n_point, sd, s + x, near, -direction, robot_radius, height, reach))
    return ok & back


def _within_via_vertex(hull: Hull, normal: NDArray[np.float64], sd: NDArray[np.float64], s: NDArray[np.float64],
                       arc: NDArray[np.float64], direction: int, robot_radius: float, height: float,
                       reach: float) -> NDArray[np.bool_]:
    """A second bound for blockers less than ``arc`` away in ``direction``, through the first vertex ``v`` ahead.

    The unrolled bound pays ``sd Theta`` for the turn of the offset curve at a corner; the chord through the
    corner is shorter. Blockers before ``v`` (on the robot's own edge) are within ``sqrt(a^2 + drop^2)``,
    ``a`` the arc to ``v``; blockers past ``v`` within ``|r - v| + |v - q|``, where ``|v - q| <=
    sqrt(X^2 + h^2)`` while they lie on the edge leaving ``v`` (``q - v`` is then a boundary chord plus a
    lift along that edge's normal, at right angles). When the arc runs past that edge's far vertex ``v2``
    too, the blockers on the edge are within ``|r - v| + sqrt(L^2 + h^2)`` (``L`` its length) and those
    beyond ``v2`` within ``|r - v2|`` plus their own lifted chord from ``v2`` (``X + h`` past a third vertex);
    this is never looser than the ``X + h`` from ``v`` it replaces (``|r - v2| <= |r - v| + L``), and it is
    what lets a tug held at a corner of a short edge (fleet6's 0.8 m ends) verify the point round the next
    corner. Along the lane towards ``v`` all these terms shrink; inside ``v``'s normal cone they are constant.
    """
    starts = np.concatenate(([0.0], np.cumsum(hull.edge_lengths)[:-1]))
    kk = len(hull.vertices)
    s = np.mod(s, hull.perimeter)
    k = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, kk - 1)
    offset = s - starts[k]
    if direction > 0:
        v_idx = np.where(offset <= 0.0, k, (k + 1) % kk)
        to_v = np.where(offset <= 0.0, 0.0, hull.edge_lengths[k] - offset)
        after = v_idx  # the edge leaving v counter-clockwise
        v2_idx = (v_idx + 1) % kk  # the vertex at its far end, and the edge leaving that one
        after2 = v2_idx
    else:
        v_idx = k
        to_v = offset
        after = (k - 1) % kk  # the edge ending at v, walked clockwise
        v2_idx = after
        after2 = (after - 1) % kk
    rbar, _, _ = boundary_at(hull, s)
    r = rbar + np.maximum(sd, 0.0)[:, None] * normal
    r_v = np.hypot(*(r - hull.vertices[v_idx]).T)
    past = np.maximum(arc - to_v, 0.0)
    h = robot_radius + height
    length = hull.edge_lengths[after]
    # past the second vertex v2 as well: the blockers on the edge between v and v2 within |r - v| +
    # sqrt(L^2 + h^2), those beyond v2 within |r - v2| + their own lifted chord (X + h past a third)
    past2 = past - length
    r_v2 = np.hypot(*(r - hull.vertices[v2_idx]).T)
    v_q2 = np.where(past2 <= hull.edge_lengths[after2], np.sqrt(past2 * past2 + h * h), past2 + h)
    two = np.maximum(np.sqrt(length * length + h * h), r_v2 + v_q2 - r_v)
    v_q = np.where(past <= length, np.sqrt(past * past + h * h), two)
    drop = np.maximum(np.abs(sd - robot_radius), np.abs(sd - robot_radius - height))
    before = np.sqrt(np.minimum(arc, to_v) ** 2 + drop * drop)
    return (arc > to_v) & (sd > 0.0) & (np.maximum(before, r_v + v_q) <= reach)


def _within(hull: Hull, normal: NDArray[np.float64], sd: NDArray[np.float64], s: NDArray[np.float64],
            arc: NDArray[np.float64], direction: int, robot_radius: float, height: float,
            reach: float) -> NDArray[np.bool_]:
    """The unrolled bound of :func:`sees_blockers` for blockers less than ``arc`` away in ``direction``."""
    # blocked arcs are open: the normal that matters is the one just inside the end (no jump at a vertex)
    _, k_far, _ = boundary_at(hull, s + direction * np.maximum(arc - 1e-9, 0.0))
    n_far = hull.normals[k_far]
    turn = np.arctan2(normal[:, 0] * n_far[:, 1] - normal[:, 1] * n_far[:, 0],
                      normal[:, 0] * n_far[:, 0] + normal[:, 1] * n_far[:, 1])
    theta = np.mod(direction * turn, 2.0 * np.pi)
    along = arc + np.maximum(sd, 0.0) * theta
    drop = np.maximum(np.abs(sd - robot_radius), np.abs(sd - robot_radius - height))
    return along * along + drop * drop <= reach * reach


def hop_over_arcs(x: NDArray[np.float64], bm: NDArray[np.int64], lo: NDArray[np.float64], hi: NDArray[np.float64],
                  right: bool) -> NDArray[np.float64]:
    """From ``x`` (per robot), hop over the chained open arcs ``(lo, hi)`` of robot ``bm`` to a free point:
    counter-clockwise (``right``) to the largest end reached, else clockwise to the smallest."""
    x = x.copy()
    for _ in range(len(bm) + 1):  # each arc covers at most once (x passes its end): ends in len + 1 rounds
        cover = (lo < x[bm]) & (x[bm] < hi)
        if not cover.any():
            break
        if right:
            np.maximum.at(x, bm[cover], hi[cover])
        else:
            np.minimum.at(x, bm[cover], lo[cover])
    return x
