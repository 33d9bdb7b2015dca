"""Grasp quality: the max-transfer metric (eq. 7), its smooth form, and the central optimum.

The paper scores a grasp by ``q = sum |r_i|`` over the robots in contact (eq. 7): with unit forces in any
direction, only the moment arms discriminate. Its controller optimises the smooth surrogate
``sum |rbar_i|`` (``rbar_i`` the closest boundary point, eq. 8) only *locally*. :func:`optimal_grasp`
computes what a central planner could achieve: ``N`` points on the hull boundary, pairwise at least
``dmin`` apart (Euclidean), maximising ``q``. A study reports the swarm's final ``q`` as a ratio of it.

Disc robots (``robot_radius`` rho > 0): the swarm's ``q`` sums the *centres*, which touch the hull on its
offset curve (edges shifted out by rho, circular arcs of radius rho round the vertices) and keep a centre
spacing ``dmin + 2 rho``. :func:`optimal_grasp` then solves the same problem on that curve, each arc
replaced by chords of at most pi/16 turning whose ends lie on the arc (:func:`offset_vertices`): the chords
lie at most ``rho (1 - cos(pi/32)) = 4.8e-3 rho`` inside the arc, so a placement on the true curve moved in
onto the chords, or back out, changes each point by at most that much (``q`` by at most ``N x`` it, pair
distances by twice it). Measured: refining to pi/64 changes ``q*`` by < 3e-4 relative (fleet6, fleet10).

How the optimum is found, and how far it is exact:

* Along one edge ``|p(s)|`` is convex in the arc length ``s`` (distance from the origin to a point moving on a
  line), so a point with room on both sides sits on a vertex (the objective cannot have an interior
  maximum on an edge); every other point is *tight* (exactly ``dmin``) against a neighbour.
* The candidate set is every vertex plus every tight chain stepped out from every vertex in both directions
  (``N`` steps each way, crossing vertices as needed), plus a uniform grid along the perimeter as insurance.
* On those candidates, sorted by arc length, a dynamic programme picks ``N`` of them with consecutive ones
  compatible (distance ``>= dmin``), one run per vertex as the forced first point (the cycle is cut there).
  Where the candidates within ``dmin`` of a point do not form one contiguous arc around it (acute vertices,
  thin hulls), the programme only relaxes the constraints, so an answer that passes the all-pairs check
  (``exact=True``) is optimal *on the candidates*; otherwise a repair-and-improve pass (coordinate ascent
  over the candidates, every pair checked) makes it feasible and the result is flagged ``exact=False``.
  The polygonised offset curve's many 169-degree vertices are no problem for contiguity.
* The candidates are not always enough: a tight chain need not contain a vertex (round the end of a narrow
  hull, ``a - b - c`` with ``b`` mid-side and ``a``, ``c`` on the long sides is a strict local maximum of the
  slide, as ``sum |p|`` is not convex along a chain that turns a corner). For disc robots the programme's
  answer is therefore polished by sliding each tight chain as one piece (:func:`_slide_chains`; it raised
  ``q*`` by 0.02-0.2 % on fleet6/fleet10/fleet50 for some vertex numberings and makes the result independent
  of the numbering there). ``robot_radius = 0`` keeps the original computation bit for bit (the paper
  reproduction's ``q*``), without the slide. Neither is proved globally optimal; ``exact`` only says the
  programme's answer was feasible.

Tested against brute-force enumeration in ``tests/core/test_grasp.py`` (points on polygons, and discs on the
finely resolved offset curve, with the chord and grid errors bracketed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from tugswarm.core.geometry import Hull

__all__ = [
    "GraspOptimum",
    "max_transfer",
    "offset_vertices",
    "smooth_max_transfer",
    "optimal_grasp",
    "optimal_grasp_vertices",
    "perimeter_points",
    "select_on_candidates",
]

_GRID = 1024  # insurance grid points along the perimeter (the chain candidates carry the exactness)
_REPAIR_CUTS = 24  # cycle cuts tried by the heuristic fallback (acute hulls only)
_ARC_STEP_RAD = np.pi / 16  # chord turning on an offset curve's vertex arcs (8 chords per right angle)


@dataclass(frozen=True, slots=True)
class GraspOptimum:
    """A centrally optimised placement of ``robots`` points on a hull boundary."""

    positions: NDArray[np.float64]
    """(N, 2) contact points in the hull body frame [m], in perimeter order."""
    q: float
    """Max-transfer quality ``sum |r_i|`` of the placement [m] (eq. 7)."""
    min_spacing_m: float
    """Smallest pairwise distance of the placement (``>= dmin``) [m]."""
    exact: bool
    """True when the dynamic programme's answer passed the all-pairs check unchanged (see module doc)."""


def max_transfer(positions: ArrayLike, in_contact: ArrayLike) -> NDArray[np.float64] | float:
    """Max-transfer quality ``q = sum |r_i|`` over the robots in contact (eq. 7).

    Args:
        positions: (..., N, 2) robot positions in the hull body frame [m].
        in_contact: (..., N) boolean mask of the robots in contact.

    Returns:
        ``q`` per leading index (a float for a single (N, 2) configuration).
    """
    p = np.asarray(positions, dtype=float)
    mask = np.asarray(in_contact, dtype=bool)
    q = np.where(mask, np.hypot(p[..., 0], p[..., 1]), 0.0).sum(axis=-1)
    return float(q) if np.ndim(q) == 0 else q


def smooth_max_transfer(closest_boundary_points: ArrayLike) -> NDArray[np.float64] | float:
    """Smooth max-transfer form ``sum |rbar_i|`` over all robots (the quantity ``g`` drives up, eq. 8-9).

    Args:
        closest_boundary_points: (..., N, 2) closest boundary points ``rbar_i`` (``Hull.closest_boundary_point``).
    """
    rbar = np.asarray(closest_boundary_points, dtype=float)
    total = np.hypot(rbar[..., 0], rbar[..., 1]).sum(axis=-1)
    return float(total) if np.ndim(total) == 0 else total


# --- perimeter parametrisation -------------------------------------------------------------------------


def _edges(vertices: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    edges = np.roll(vertices, -1, axis=0) - vertices
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    return edges, lengths, starts


def perimeter_points(vertices: ArrayLike, s: ArrayLike) -> NDArray[np.float64]:
    """Points at arc lengths ``s`` (wrapped modulo the perimeter) along a polygon's boundary.

    Args:
        vertices: (V, 2) polygon vertices in boundary order.
        s: arc lengths from vertex 0 [m].

    Returns:
        (..., 2) boundary points.
    """
    v = np.asarray(vertices, dtype=float)
    edges, lengths, starts = _edges(v)
    s = np.mod(np.asarray(s, dtype=float), lengths.sum())
    k = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(v) - 1)
    t = (s - starts[k]) / lengths[k]
    return v[k] + t[..., None] * edges[k]


def _step(vertices: NDArray[np.float64], s0: float, d: float, direction: int) -> float | None:
    """Arc length of the first boundary point after ``s0`` (in ``direction``) at distance exactly ``d``.

    Walks edge by edge; on each edge the distance to ``p(s0)`` is convex, so the first crossing of ``d`` is
    the larger root of a quadratic. Returns None when no point of the boundary is that far (tiny hull).
    """
    edges, lengths, starts = _edges(vertices)
    total = lengths.sum()
    p0 = perimeter_points(vertices, s0)
    nv = len(vertices)
    s0 = float(np.mod(s0, total))
    if direction > 0:
        k = int(np.clip(np.searchsorted(starts, s0, side="right") - 1, 0, nv - 1))
        lo = (s0 - starts[k]) / lengths[k]
    else:
        k = int(np.clip(np.searchsorted(starts, s0, side="left") - 1, 0, nv - 1)) if s0 > 0 else nv - 1
        lo = (s0 - starts[k]) / lengths[k] if s0 > 0 else 1.0
    for _ in range(nv + 1):
        a, e = vertices[k], edges[k]
        # |a + t e - p0|^2 = d^2, t in the part of the edge still ahead of us.
        w = a - p0
        qa, qb, qc = e @ e, 2.0 * (w @ e), w @ w - d * d
        disc = qb * qb - 4.0 * qa * qc
        if disc >= 0.0:
            roots = ((-qb - np.sqrt(disc)) / (2 * qa), (-qb + np.sqrt(disc)) / (2 * qa))
            if direction > 0:
                ok = [t for t in roots if lo - 1e-12 <= t <= 1.0 + 1e-12 and t >= lo]
                if ok:
                    return float(np.mod(starts[k] + min(ok) * lengths[k], total))
            else:
                ok = [t for t in roots if -1e-12 <= t <= lo + 1e-12 and t <= lo]
                if ok:
                    return float(np.mod(starts[k] + max(ok) * lengths[k], total))
        if direction > 0:
            k, lo = (k + 1) % nv, 0.0
        else:
            k, lo = (k - 1) % nv, 1.0
    return None


def _chain(vertices: NDArray[np.float64], s: float, d: float, direction: int, count: int) -> list[float]:
    chain: list[float] = []
    for _ in range(count):
        nxt = _step(vertices, s, d, direction)
        if nxt is None:
            break
        chain.append(nxt)
        s = nxt
    return chain


def _crossings(vertices: NDArray[np.float64], s0: float, d: float) -> list[float]:
    """Arc lengths of every boundary point at distance exactly ``d`` from ``p(s0)`` (all edges)."""
    edges, lengths, starts = _edges(vertices)
    p0 = perimeter_points(vertices, s0)
    found = []
    for k in range(len(vertices)):
        w = vertices[k] - p0
        qa, qb, qc = edges[k] @ edges[k], 2.0 * (w @ edges[k]), w @ w - d * d
        disc = qb * qb - 4.0 * qa * qc
        if disc < 0:
            continue
        for t in ((-qb - np.sqrt(disc)) / (2 * qa), (-qb + np.sqrt(disc)) / (2 * qa)):
            if 0.0 <= t <= 1.0:
                found.append(float(starts[k] + t * lengths[k]))
    return found


def _acute_vertices(vertices: NDArray[np.float64]) -> NDArray[np.intp]:
    before = vertices - np.roll(vertices, 1, axis=0)
    after = np.roll(vertices, -1, axis=0) - vertices
    # interior angle < 90 degrees <=> the incoming and outgoing edges make an angle > 90 degrees
    return np.flatnonzero((before * after).sum(axis=1) < 0)


def _candidates(vertices: NDArray[np.float64], robots: int, dmin: float) -> NDArray[np.float64]:
    """Candidate arc lengths: vertices, tight chains from them, a grid, and extra anchors at acute vertices.

    At an acute vertex the two neighbours of a point on the vertex can conflict with each other, so a chain
    may be tight against the point two steps back; those positions (every point ``dmin`` away from a chain
    point near the vertex, on any edge) are added as anchors of further chains.
    """
    _, lengths, starts = _edges(vertices)
    total = lengths.sum()
    arcs: list[list[float] | NDArray[np.float64]] = [starts, np.linspace(0.0, total, _GRID, endpoint=False)]
    level1: list[float] = []
    for s_vertex in starts:
        for direction in (1, -1):
            chain = _chain(vertices, float(s_vertex), dmin, direction, robots)
            arcs.append(chain)
            level1.extend(chain)
    acute = starts[_acute_vertices(vertices)]
    if len(acute):
        near = [s for s in level1 if np.min(np.abs(np.mod(s - acute + total / 2, total) - total / 2)) <= 3 * dmin]
        for s in near:
            for anchor in _crossings(vertices, s, dmin):
                arcs.append([anchor])
                for direction in (1, -1):
                    arcs.append(_chain(vertices, anchor, dmin, direction, robots))
    s_all = np.mod(np.concatenate([np.asarray(a, dtype=float) for a in arcs]), total)
    return np.unique(np.round(s_all, 12))


# --- selection on a candidate set --------------------------------------------------------------------------


def _dp_from(points: NDArray[np.float64], values: NDArray[np.float64], dist: NDArray[np.float64],
             dmin: float, n: int, start: int) -> tuple[float, NDArray[np.intp]] | None:
    """Best ``n`` candidates in cyclic order with ``start`` forced first; None when nothing is feasible."""
    m = len(points)
    order = np.roll(np.arange(m), -start)
    d = dist[np.ix_(order, order)]
    f = values[order]
    ok = d >= dmin
    # lim[j]: the nearest compatible predecessor walking back from j; everything behind it is taken to be
    # compatible too (the contiguity assumption of the module doc; the caller checks all pairs).
    before = np.triu(ok, k=1)  # before[i, j]: i < j and compatible
    lim = np.where(before, np.arange(m)[:, None], -1).max(axis=0)
    # wrap: the last chosen point must be clear of the forced first one (walking back from the end)
    near_start = ~ok[0]
    near_start[0] = False
    tail = m
    while tail - 1 > 0 and near_start[tail - 1]:
        tail -= 1
    if n == 1:
        return float(f[0]), order[:1]
    neg = -np.inf
    best = np.full(m, neg)
    best[0] = f[0]
    back = np.zeros((n, m), dtype=np.intp)
    for k in range(1, n):
        running = np.maximum.accumulate(best)
        # argmax of the prefix maximum, for the backtrack
        is_new = np.concatenate([[True], running[1:] > running[:-1]])
        run_arg = np.maximum.accumulate(np.where(is_new, np.arange(m), 0))
        safe = np.maximum(lim, 0)
        new = np.where(lim >= 0, f + running[safe], neg)
        new[0] = neg
        back[k] = run_arg[safe]
        best = new
    best[tail:] = neg
    j = int(np.argmax(best))
    if not np.isfinite(best[j]):
        return None
    chosen = [j]
    for k in range(n - 1, 0, -1):
        j = int(back[k][j])
        chosen.append(j)
    chosen.reverse()
    return float(best[chosen[-1]]), order[np.asarray(chosen)]


def select_on_candidates(points: ArrayLike, dmin: float, n: int, starts: ArrayLike | None = None
                         ) -> tuple[float, NDArray[np.intp]] | None:
    """Choose ``n`` of the candidate ``points`` (in boundary order) maximising ``sum |p|``, pairs ``>= dmin``.

    The dynamic programme of the module doc, one run per forced first candidate in ``starts`` (default: all),
    then an all-pairs check. Returns ``(q, indices)`` or None if it finds no feasible choice; the caller
    checks feasibility of non-consecutive pairs (:func:`optimal_grasp_vertices` repairs).
    """
    p = np.asarray(points, dtype=float)
    values = np.hypot(p[:, 0], p[:, 1])
    dist = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    best: tuple[float, NDArray[np.intp]] | None = None
    for start in range(len(p)) if starts is None else np.asarray(starts, dtype=np.intp):
        found = _dp_from(p, values, dist, dmin, n, int(start))
        if found is not None and (best is None or found[0] > best[0] + 1e-12):
            best = found
    return best


def _feasible(dist: NDArray[np.float64], chosen: NDArray[np.intp], dmin: float) -> bool:
    sub = dist[np.ix_(chosen, chosen)] + np.eye(len(chosen)) * 1e9
    return bool(sub.min() >= dmin - 1e-12)


def _repair(dist: NDArray[np.float64], values: NDArray[np.float64], chosen: list[int], dmin: float) -> list[int]:
    """Make a choice feasible (drop the worst offender, re-insert it at the best free candidate) and improve it.

    Coordinate ascent: every point in turn moves to the best candidate compatible with all the others,
    until no move gains. Only used when the contiguity assumption failed.
    """
    chosen = list(chosen)
    for _ in range(len(chosen) * len(chosen)):
        sub = dist[np.ix_(chosen, chosen)] + np.eye(len(chosen)) * 1e9
        bad = (sub < dmin - 1e-12).sum(axis=1)
        if bad.max() == 0:
            break
        worst = int(np.argmax(bad))
        others = chosen[:worst] + chosen[worst + 1:]
        free = (dist[others] >= dmin - 1e-12).all(axis=0)
        free[others] = False
        if not free.any():
            raise ValueError("robots: no feasible placement found with this spacing")
        chosen[worst] = int(np.argmax(np.where(free, values, -np.inf)))
    improved = True
    while improved:
        improved = False
        for i in range(len(chosen)):
            others = chosen[:i] + chosen[i + 1:]
            free = (dist[others] >= dmin - 1e-12).all(axis=0) if others else np.ones(len(values), bool)
            free[others] = False
            j = int(np.argmax(np.where(free, values, -np.inf)))
            if values[j] > values[chosen[i]] + 1e-12:
                chosen[i] = j
                improved = True
    return chosen


def _slide_chains(vertices: NDArray[np.float64], s: NDArray[np.float64], spacing: float) -> NDArray[np.float64]:
    """Improve a feasible placement by sliding each maximal tight chain along the boundary as one piece.

    A tight chain (consecutive points exactly ``spacing`` apart) need not contain a vertex: round the end of
    a narrow hull three points ``a - b - c`` with ``b`` on the short side and ``a``, ``c`` on the long sides can
    be a strict local maximum of ``q`` along the slide (``sum |p|`` is not convex along it when the chain turns a
    corner). The chain is re-stepped from its first point (:func:`_step`) over ``+-spacing`` (sampled, then
    golden-section refined); a move is kept only if every pair stays ``>= spacing`` and the order is kept.
    """
    _, lengths, _ = _edges(vertices)
    total = float(lengths.sum())
    s = np.sort(np.mod(np.asarray(s, dtype=float), total))
    n = len(s)
    if n < 2:
        return s

    def place(first: float, k: int) -> list[float] | None:
        chain = [float(np.mod(first, total))]
        for _ in range(k - 1):
            nxt = _step(vertices, chain[-1], spacing, 1)
            if nxt is None:
                return None
            chain.append(nxt)
        return chain

    for _ in range(2 * n):
        p = perimeter_points(vertices, s)
        gap = np.hypot(*(np.roll(p, -1, axis=0) - p).T)
        tight = gap <= spacing * (1.0 + 1e-9)
        if tight.all():
            break
        improved = False
        for a in np.flatnonzero(~np.roll(tight, 1)):  # a: first point of a run (not tight with its predecessor)
            k = 1
            while tight[(a + k - 1) % n]:
                k += 1
            if k < 2:
                continue
            members = (a + np.arange(k)) % n
            others = np.setdiff1d(np.arange(n), members)
            before, after = s[(a - 1) % n], s[(a + k) % n]
            span = np.mod(after - before, total) if len(others) else total

            def value(first: float) -> float:
                chain = place(first, k)
                if chain is None:
                    return -np.inf
                off = np.mod(np.asarray(chain) - before, total)
                if len(others) and not (0.0 < off[0] and np.all(np.diff(off) > 0) and off[-1] < span):
                    return -np.inf
                q = perimeter_points(vertices, chain)
                if len(others):
                    rest = perimeter_points(vertices, s[others])
                    if np.hypot(*(q[:, None] - rest[None]).transpose(2, 0, 1)).min() < spacing - 1e-12:
                        return -np.inf
                return float(np.hypot(q[:, 0], q[:, 1]).sum())

            current = float(np.hypot(*p[members].T).sum())
            grid = s[a] + np.linspace(-spacing, spacing, 81)
            vals = np.array([value(x) for x in grid])
            j = int(np.argmax(vals))
            lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, len(grid) - 1)]
            best_x, best_v = grid[j], vals[j]
            g = (np.sqrt(5.0) - 1.0) / 2.0
            for _ in range(40):
                x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
                v1, v2 = value(x1), value(x2)
                for x, val in ((x1, v1), (x2, v2)):
                    if val > best_v:
                        best_x, best_v = x, val
                if v1 >= v2:
                    hi = x2
                else:
                    lo = x1
            if best_v > current + 1e-12:
                chain = place(best_x, k)
                s = s.copy()
                s[members] = chain
                s = np.sort(s)
                improved = True
                break  # runs changed: recompute them
        if not improved:
            break
    return s


def optimal_grasp_vertices(vertices: ArrayLike, robots: int, dmin: float) -> GraspOptimum:
    """Central optimum for a convex polygon given by its vertices (in boundary order); see :func:`optimal_grasp`."""
    return _optimum(np.asarray(vertices, dtype=float), robots, dmin, slide=False)


def _optimum(vertices: NDArray[np.float64], robots: int, dmin: float, *, slide: bool) -> GraspOptimum:
    v = vertices
    if robots < 1:
        raise ValueError(f"robots: must be >= 1, got {robots}")
    if not dmin > 0:
        raise ValueError(f"dmin: must be > 0, got {dmin}")
    _, lengths, starts = _edges(v)
    if robots * dmin > lengths.sum():
        raise ValueError(f"robots: {robots} points {dmin} apart do not fit on a perimeter of {lengths.sum():.3f} m")
    s = _candidates(v, robots, dmin)
    pts = perimeter_points(v, s)
    values = np.hypot(pts[:, 0], pts[:, 1])
    dist = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
    vertex_idx = np.searchsorted(s, np.round(starts, 12))
    vertex_idx = vertex_idx[vertex_idx < len(s)]
    found = select_on_candidates(pts, dmin, robots, starts=vertex_idx)
    if found is None:
        raise ValueError(f"robots: no feasible placement of {robots} points {dmin} apart found")
    chosen = found[1]
    exact = _feasible(dist, chosen, dmin)
    if not exact:
        # heuristic fallback: repair-and-improve the programme's answer for many cycle cuts, keep the best
        best_q, best = -np.inf, chosen
        cuts = np.unique(np.concatenate([vertex_idx, np.linspace(0, len(s) - 1, _REPAIR_CUTS).astype(np.intp)]))
        for cut in cuts:
            attempt = _dp_from(pts, values, dist, dmin, robots, int(cut))
            if attempt is None:
                continue
            repaired = _repair(dist, values, list(attempt[1]), dmin)
            if values[repaired].sum() > best_q + 1e-12:
                best_q, best = float(values[repaired].sum()), np.asarray(repaired, dtype=np.intp)
        chosen = best
    chosen = np.sort(chosen)
    positions = pts[chosen]
    if slide:
        slid = perimeter_points(v, _slide_chains(v, s[chosen], dmin))
        if np.hypot(*slid.T).sum() > values[chosen].sum() + 1e-12:
            positions = slid
    sub = np.hypot(*(positions[:, None] - positions[None]).transpose(2, 0, 1)) + np.eye(len(chosen)) * 1e9
    return GraspOptimum(
        positions=positions,
        q=float(np.hypot(positions[:, 0], positions[:, 1]).sum()),
        min_spacing_m=float(sub.min()) if len(chosen) > 1 else float("inf"),
        exact=exact,
    )


def offset_vertices(vertices: ArrayLike, radius: float, arc_step_rad: float = _ARC_STEP_RAD) -> NDArray[np.float64]:
    """The hull's offset curve at ``radius`` (where disc centres touching it lie), as a convex polygon.

    Each edge is shifted out by ``radius`` along its normal; the circular arc of radius ``radius`` around each
    vertex (turning by the exterior angle ``theta``) is replaced by ``ceil(theta / arc_step_rad)`` chords whose
    ends lie on the arc. The chords lie inside the arc by at most ``radius (1 - cos(arc_step_rad / 2))``
    (``radius x 4.8e-3`` at the default pi/16). ``radius = 0`` returns the vertices unchanged.

    Args:
        vertices: (V, 2) convex polygon, either orientation (returned counter-clockwise).
        radius: offset distance [m], ``>= 0``.
        arc_step_rad: largest turning of one chord [rad].
    """
    v = np.asarray(vertices, dtype=float)
    if not radius >= 0:
        raise ValueError(f"robot_radius: must be >= 0, got {radius}")
    if radius == 0:
        return v
    area2 = float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
    if area2 < 0:
        v = v[::-1]
    e = np.roll(v, -1, axis=0) - v
    normal_angle = np.arctan2(-e[:, 0], e[:, 1])  # outward normal of edge k (counter-clockwise polygon)
    points = []
    for k in range(len(v)):
        start = normal_angle[k - 1]
        turn = float(np.mod(normal_angle[k] - start, 2 * np.pi))
        segments = max(1, int(np.ceil(turn / arc_step_rad - 1e-9)))
        phi = start + turn * np.arange(segments + 1) / segments
        points.append(v[k] + radius * np.column_stack((np.cos(phi), np.sin(phi))))
    return np.concatenate(points)


def optimal_grasp(hull: Hull, robots: int, dmin: float, robot_radius: float = 0.0) -> GraspOptimum:
    """Centrally optimised placement of ``robots`` disc centres around the hull, maximising ``sum |r_i|``.

    The centres of discs of radius ``robot_radius`` touching the hull lie on its offset curve
    (:func:`offset_vertices`) and keep a centre spacing ``dmin + 2 robot_radius`` (clearance ``dmin``): the
    same placement the study's ``q`` measures (robot centres). ``robot_radius = 0`` is the paper's case,
    points on the hull ``dmin`` apart (exactly the same computation as before the parameter existed).

    Args:
        hull: the convex hull (body frame, origin at the centre of mass).
        robots: number of points N.
        dmin: minimum pairwise clearance [m] (Euclidean spacing of the points when ``robot_radius = 0``).
        robot_radius: radius of each robot disc [m] (``FieldParams.robot_radius``).

    Returns:
        The placement (centres) and its max-transfer quality ``q``.

    Raises:
        ValueError: ``robots`` < 1, ``dmin`` <= 0, ``robot_radius`` < 0, or the points cannot fit.
    """
    if robot_radius == 0:
        return optimal_grasp_vertices(hull.vertices, robots, dmin)
    return _optimum(offset_vertices(hull.vertices, robot_radius), robots, dmin + 2.0 * robot_radius, slide=True)
