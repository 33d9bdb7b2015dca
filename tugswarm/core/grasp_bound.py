"""A lower bound on the time to grasp of *any* controller (central and omniscient included).

Issue 6 measures time to grasp against the straight-line bound ``max_i (d_i - rho - tol) / vmax``, which
ignores that robots must go round the hull and must not share a landing spot. :func:`time_lower_bound`
adds both, keeping every step a *necessary* condition of a grasp at time ``T`` (docs/capture-study/
lower-bound.md has the argument at length), so no controller can grasp before the value it returns:

* the model: robot centres move at speed ``<= vmax`` along paths outside the interior of ``K_rho`` (the
  hull grown by the robot radius ``rho``: clearance ``sd - rho >= 0``, the study's hull-collision rule);
  a grasp at ``T`` puts every centre ``p_k`` in the band ``rho <= sd(p_k) <= R = rho + tol`` with pair
  distances ``>= L = dmin - spacing_tolerance + 2 rho`` (the study's spacing floor);
* **outer points**: ``o_k = pi(p_k) + R n_k`` (``pi`` the closest hull point, ``n_k`` the outward normal
  there) lies on the offset curve ``C_R = boundary of K_R``. By monotonicity of the normal cone,
  ``|o_i - o_j|^2 >= |p_i - p_j|^2 - (d_i - d_j)^2 >= L^2 - tol^2``, and on a convex closed curve the arc
  between two points is at least their chord, so consecutive ``o_k`` are ``>= L' = sqrt(L^2 - tol^2)``
  apart in arc length along ``C_R`` (both ways round);
* **reach**: the segment ``p_k -> o_k`` (length ``R - d_k <= tol``) stays outside ``K_rho``, so
  ``g_k(o_k) <= vmax T + tol``, ``g_k`` the shortest path from the start avoiding ``K_rho``. ``g_k`` is
  computed exactly around a polygon ``Q`` inscribed in ``K_rho`` (vertices on the corner arcs; ``Q = hull``
  when ``rho = 0``): ``Q`` is smaller, so its paths are shorter and the bound stays valid. It is sampled
  on ``C_R`` every ``delta`` of arc length; ``g_k`` is 1-Lipschitz in arc length (the arc is a path
  outside ``Q``), so every reachable point lies within ``delta / 2`` of a sample with
  ``g <= vmax T + tol + delta / 2``: the reachable set is covered by an arc ``A_k(T)`` (the smallest arc
  containing those samples' ``delta``-cells);
* **counting** (Hall-type): the ``o_k`` of the robots whose ``A_k`` lies inside a proper window of arc
  length ``w`` are ``>= L'`` apart inside it, so there are at most ``floor(w / L') + 1`` of them; on the
  whole curve at most ``floor(P_R / L')``. Only windows from an arc's start to an arc's end need checking.
  The counting is necessary, not sufficient (release/deadline windows can defeat it), so the returned
  time can be lower than the exact optimum of the relaxed placement problem: still a valid bound;
* bisection returns a ``T`` *proved infeasible* (every ``lo`` it keeps was tested), and the bound is
  ``max(straight-line, that T)``; a grasp, once reached, persists (attached robots hold), so any time below
  an infeasible one is infeasible too. The covering arcs are not strictly monotone in ``T`` (the smallest
  arc covering a growing set can flip sides), which can only cost the bisection tightness, never validity.

Ignored (each only makes the true optimum later): inter-robot collisions and spacing *en route*,
acceleration and turning limits, the workspace wall, and every robot but the counted ones in a window.

Pure: numpy only, no clock, no randomness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tugswarm.core.geometry import Hull

__all__ = ["GraspTimeBound", "counting_feasible", "geodesic_lengths", "ghost_upper_bound", "greedy_placement",
           "inscribed_offset_polygon", "offset_curve", "reachable_arcs", "time_lower_bound"]

_EPS = 1e-9
"""Slack [m] always given in the bound's favour (towards 'reachable', 'free', 'fits')."""


@dataclass(frozen=True, slots=True)
class GraspTimeBound:
    """One trial's bound."""

    t_lb_s: float
    """The lower bound on the time to grasp [s]: ``max(straight_line_s, counting_s)``."""
    straight_line_s: float
    """``max_k max(d_k - rho - tol, 0) / vmax`` (the study's bound) [s]."""
    counting_s: float
    """The largest time the counting proved infeasible (0 when the straight-line time passes it) [s]."""
    spacing_m: float
    """``L'``: the arc spacing the counting used [m]."""
    curve_length_m: float
    """Length of the offset curve ``C_R`` [m]."""


def inscribed_offset_polygon(hull: Hull, rho: float, chords_per_corner: int = 8, *,
                             circumscribed: bool = False) -> NDArray[np.float64]:
    """(K, 2) CCW polygon inside ``K_rho`` (the hull grown by ``rho``): each corner arc replaced by chords
    whose ends lie on the arc; ``circumscribed``: one containing it (tangents at the chords' mid-angles,
    corners at ``rho / cos(half step)``). ``rho = 0``: the hull's own vertices."""
    v, n = hull.vertices, hull.normals
    if rho <= 0.0:
        return np.array(v, dtype=float)
    pts = []
    for i in range(len(v)):
        a0 = math.atan2(n[i - 1, 1], n[i - 1, 0])
        turn = (math.atan2(n[i, 1], n[i, 0]) - a0) % (2.0 * math.pi)
        ang = a0 + turn * np.linspace(0.0, 1.0, chords_per_corner + 1)
        r = rho
        if circumscribed:
            step = turn / chords_per_corner
            ang, r = 0.5 * (ang[1:] + ang[:-1]), rho / math.cos(0.5 * step)
        pts.append(v[i] + r * np.column_stack((np.cos(ang), np.sin(ang))))
    return np.concatenate(pts)


def offset_curve(hull: Hull, offset_m: float, sample_m: float) -> tuple[NDArray[np.float64], float, float]:
    """Samples of the offset curve ``C_R`` (``R = offset_m``): ``(points (M, 2), spacing, length)``.

    Sample ``m`` sits at arc length ``(m + 1/2) * spacing`` from vertex 0's arc start (each corner: an arc of
    radius ``R`` turning from the previous edge's normal to the next; each edge: shifted out by ``R``);
    ``spacing = length / M <= sample_m``.
    """
    v, n, e = hull.vertices, hull.normals, hull.edge_lengths
    k = len(v)
    turns = np.array([(math.atan2(n[i, 1], n[i, 0]) - math.atan2(n[i - 1, 1], n[i - 1, 0])) % (2 * math.pi)
                      for i in range(k)])
    pieces = np.empty(2 * k)  # corner i arc, then edge i
    pieces[0::2] = offset_m * turns
    pieces[1::2] = e
    length = float(pieces.sum())
    m = max(int(math.ceil(length / sample_m)), 1)
    spacing = length / m
    s = (np.arange(m) + 0.5) * spacing
    cum = np.concatenate(([0.0], np.cumsum(pieces)))
    piece = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, 2 * k - 1)
    local = s - cum[piece]
    out = np.empty((m, 2))
    for i in range(k):
        arc = piece == 2 * i
        if arc.any():
            a = math.atan2(n[i - 1, 1], n[i - 1, 0]) + local[arc] / offset_m
            out[arc] = v[i] + offset_m * np.column_stack((np.cos(a), np.sin(a)))
        edge = piece == 2 * i + 1
        out[edge] = v[i] + offset_m * n[i] + local[edge, None] * hull.tangents[i]
    return out, spacing, length


def geodesic_lengths(start: ArrayLike, targets: ArrayLike, polygon: ArrayLike) -> NDArray[np.float64]:
    """(M,) shortest path lengths from ``start`` to each target avoiding the interior of a convex CCW
    ``polygon`` (start and targets outside it or on it). Exact, up to ``_EPS`` given towards 'free'.

    A segment misses the open polygon iff an edge normal or the segment's own normal separates them
    (separating axes); otherwise the path bends only at polygon vertices, the last one visible from the
    target, and from the start to a vertex it is a visible vertex plus the shorter boundary chain.
    """
    s = np.asarray(start, dtype=float)
    o = np.asarray(targets, dtype=float).reshape(-1, 2)
    q = np.asarray(polygon, dtype=float)
    edge = np.roll(q, -1, axis=0) - q
    elen = np.hypot(edge[:, 0], edge[:, 1])
    nrm = np.column_stack((edge[:, 1], -edge[:, 0])) / elen[:, None]  # outward for CCW
    c = (q * nrm).sum(axis=1)
    side_s = nrm @ s - c                   # (K,) >= 0: on the outer side of edge line i
    side_o = o @ nrm.T - c                 # (M, K)
    free = ((side_s >= -_EPS) & (side_o >= -_EPS)).any(axis=1)
    d = o - s
    cross = d[:, None, 0] * (q[None, :, 1] - s[1]) - d[:, None, 1] * (q[None, :, 0] - s[0])  # (M, K)
    free |= (cross >= -_EPS).all(axis=1) | (cross <= _EPS).all(axis=1)
    direct = np.hypot(d[:, 0], d[:, 1])
    # vertex i joins edges i-1 and i: visible from a point on the outer side of either line
    vis_s = (side_s >= -_EPS) | (np.roll(side_s, 1) >= -_EPS)
    vis_o = (side_o >= -_EPS) | (np.roll(side_o, 1, axis=1) >= -_EPS)
    cum = np.concatenate(([0.0], np.cumsum(elen)[:-1]))
    per = float(elen.sum())
    lin = np.abs(cum[:, None] - cum[None, :])
    chain = np.minimum(lin, per - lin)     # (K, K) shorter boundary chain
    to_vertex = np.hypot(q[:, 0] - s[0], q[:, 1] - s[1])
    geo_v = np.where(vis_s[:, None], to_vertex[:, None] + chain, np.inf).min(axis=0)  # (K,)
    last = np.hypot(o[:, None, 0] - q[None, :, 0], o[:, None, 1] - q[None, :, 1])     # (M, K)
    around = np.where(vis_o, geo_v[None, :] + last, np.inf).min(axis=1)
    return np.where(free, direct, around)  # around >= direct (triangle inequality)


def reachable_arcs(reach: NDArray[np.bool_], spacing: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per row of ``reach`` (N, M) (sample ``m`` at ``(m + 1/2) spacing``): the smallest arc covering the
    reachable samples' cells, as ``(start, length)``; length ``M * spacing``: the whole curve, ``-1``: none.
    Arcs are padded by ``_EPS`` on both sides."""
    n, m = reach.shape
    start = np.zeros(n)
    length = np.full(n, -1.0)
    for k in range(n):
        idx = np.flatnonzero(reach[k])
        if idx.size == 0:
            continue
        if idx.size == m:
            length[k] = m * spacing
            continue
        gaps = np.diff(np.concatenate((idx, [idx[0] + m])))  # gap after each reached sample
        g = int(np.argmax(gaps))
        first = idx[(g + 1) % idx.size]
        span = m - (int(gaps[g]) - 1)                       # cells from `first` to the last before the gap
        start[k] = first * spacing - _EPS
        length[k] = span * spacing + 2 * _EPS
    return start, length


def counting_feasible(start: NDArray[np.float64], length: NDArray[np.float64], curve_length: float,
                      spacing: float) -> bool:
    """Hall-type counting: for every proper window (an arc's start to an arc's end) the arcs inside it number
    at most ``floor(w / spacing) + 1``; on the whole curve at most ``floor(P / spacing)``."""
    n = len(start)
    if (length < 0).any():
        return False
    if n > math.floor(curve_length / spacing + _EPS):
        return False
    part = length < curve_length
    a, ln = start[part], length[part]
    if a.size < 2:
        return True
    off = (a[None, :] - a[:, None]) % curve_length        # (i, k): arc k's start from arc i's start
    ends = off + ln[None, :]
    inside = ends[:, None, :] <= ends[:, :, None] + _EPS  # (i, j, k): arc k inside window i -> end of j
    count = inside.sum(axis=2)
    w = ends
    proper = w < curve_length
    cap = np.floor(w / spacing + _EPS) + 1
    return not bool((proper & (count > cap)).any())


def time_lower_bound(hull: Hull, starts: ArrayLike, *, robot_radius_m: float, capture_tolerance_m: float,
                     centre_spacing_m: float, vmax_mps: float, sample_m: float = 2e-3,
                     rel_tol: float = 1e-4, chords_per_corner: int = 8) -> GraspTimeBound:
    """The lower bound on one trial's time to grasp (module doc): ``starts`` (N, 2) in the hull frame,
    ``centre_spacing_m`` the smallest allowed centre distance ``L``; bisection to ``rel_tol``."""
    p = np.asarray(starts, dtype=float).reshape(-1, 2)
    rho, tol = float(robot_radius_m), float(capture_tolerance_m)
    if centre_spacing_m <= tol:
        raise ValueError(f"centre_spacing_m: must exceed capture_tolerance_m ({centre_spacing_m} <= {tol})")
    spacing = math.sqrt(centre_spacing_m ** 2 - tol ** 2)
    dist = np.asarray(hull.distance(p), dtype=float)
    straight = float(np.maximum(dist - rho - tol, 0.0).max()) / vmax_mps
    pts, cell, curve = offset_curve(hull, rho + tol, sample_m)
    poly = inscribed_offset_polygon(hull, rho, chords_per_corner)
    g = np.stack([geodesic_lengths(x, pts, poly) for x in p])  # (N, M)

    def feasible(t: float) -> bool:
        reach = g <= vmax_mps * t + tol + 0.5 * cell + _EPS
        return counting_feasible(*reachable_arcs(reach, cell), curve, spacing)

    result = dict(straight_line_s=straight, spacing_m=spacing, curve_length_m=curve)
    if feasible(straight):
        return GraspTimeBound(t_lb_s=straight, counting_s=0.0, **result)
    lo, hi = straight, (float(g.max()) + cell) / vmax_mps
    if not feasible(hi):  # all arcs whole: only the whole-curve count can fail, and then nothing fits
        return GraspTimeBound(t_lb_s=math.inf, counting_s=math.inf, **result)
    while hi - lo > rel_tol * max(hi, 1e-9):
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return GraspTimeBound(t_lb_s=lo, counting_s=lo, **result)


def _next_true(mask: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Per row of (N, M) ``mask``, on the doubled (unwrapped) index range: the first index ``>= j`` where the
    mask holds (``2 M``: none)."""
    n, m = mask.shape
    big = 2 * m
    two = np.concatenate((mask, mask), axis=1)
    val = np.where(two, np.arange(2 * m)[None, :], big)
    return np.minimum.accumulate(val[:, ::-1], axis=1)[:, ::-1]


def greedy_placement(reach: NDArray[np.bool_], points: NDArray[np.float64], centre_spacing_m: float
                     ) -> NDArray[np.intp] | None:
    """A placement: sample index per robot, ``reach[k, index]`` true, pairwise Euclidean ``>= L``; or None.

    Earliest-deadline list placement round the curve, cut once at each robot's first reachable sample: at
    the running position, of the robots that can land there the one whose reachable run ends first lands;
    the position then moves on to the first sample ``>= L`` from every robot landed. A heuristic (it can
    miss a placement that exists): what it finds is a witness, never a bound by itself.
    """
    n, m = reach.shape
    nxt_in = _next_true(reach)            # first reachable index >= j
    nxt_out = _next_true(~reach)          # first unreachable index >= j: the run through j ends before it
    l2 = centre_spacing_m * centre_spacing_m - _EPS
    # far[i]: first sample after i at least L away (chords grow while moving away on a convex curve)
    far = np.full(m, -1, dtype=np.int64)
    for off in range(1, m):
        d = points[(np.arange(m) + off) % m] - points
        hit = (far < 0) & (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] >= l2)
        far[hit] = off
        if (far >= 0).all():
            break
    far[far < 0] = m
    cuts = sorted({int(nxt_in[k, 0]) % m for k in range(n) if nxt_in[k, 0] < 2 * m})
    for cut in cuts:
        where: list[int] = []
        placed: list[int] = []
        todo = np.ones(n, dtype=bool)
        x = cut
        while todo.any() and x < cut + m:
            xm = x % m
            base = x - xm
            cand = np.flatnonzero(todo & reach[:, xm])
            if not cand.size:
                x = int((nxt_in[todo, xm] + base).min())
                continue
            if where:
                d = points[np.array(where) % m] - points[xm]
                if (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] < l2).any():
                    x += 1
                    continue
            k = int(cand[np.argmin(nxt_out[cand, xm])])
            placed.append(k)
            where.append(x)
            todo[k] = False
            x += int(far[xm])
        if not todo.any():
            out = np.empty(n, dtype=np.intp)
            out[placed] = np.array(where) % m
            p = points[out]
            d2 = ((p[:, None] - p[None]) ** 2).sum(axis=2) + np.eye(n) * 1e9
            if (d2 >= l2).all():
                return out
    return None


def ghost_upper_bound(hull: Hull, starts: ArrayLike, *, robot_radius_m: float, capture_tolerance_m: float,
                      centre_spacing_m: float, vmax_mps: float, lower_s: float, sample_m: float = 5e-3,
                      rel_tol: float = 2e-3, chords_per_corner: int = 8) -> float:
    """An *upper* bound on the ghost problem (robots that pass through each other en route): the smallest
    ``T`` found (bisection from ``lower_s``) at which :func:`greedy_placement` puts every robot on the curve
    ``C_R`` (``sd - rho = tol``: attached) pairwise ``>= L`` apart, each reachable in ``vmax T`` round a
    polygon *containing* ``K_rho``. ``inf``: no placement found even with the whole curve reachable.
    Not an upper bound on the real problem: it ignores collisions en route."""
    p = np.asarray(starts, dtype=float).reshape(-1, 2)
    rho, tol = float(robot_radius_m), float(capture_tolerance_m)
    poly = inscribed_offset_polygon(hull, rho, chords_per_corner, circumscribed=True)
    if rho > 0 and rho * (1.0 / math.cos(0.5 * math.pi / chords_per_corner) - 1.0) >= tol:
        raise ValueError("chords_per_corner: the circumscribed polygon reaches past the curve C_R")
    pts, _, _ = offset_curve(hull, rho + tol, sample_m)
    g = np.stack([geodesic_lengths(x, pts, poly) for x in p]) + 2 * _EPS

    def placed(t: float) -> bool:
        return greedy_placement(g <= vmax_mps * t, pts, centre_spacing_m) is not None

    lo, hi = lower_s, float(g.max()) / vmax_mps
    if placed(lo):
        return lo
    if not placed(hi):
        return math.inf
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        if placed(mid):
            hi = mid
        else:
            lo = mid
    return hi
