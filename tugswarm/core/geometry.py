"""Convex hull of the barge in its body frame: validation, projection, distances.

Frame: the barge body frame, origin at the centre of mass, x forward, y to port (metres). A
:class:`Hull` is a strictly convex polygon stored with counter-clockwise vertices; edge ``k`` runs
from ``vertices[k]`` to ``vertices[(k + 1) % K]``, its unit tangent is ``tangents[k]`` and its
outward unit normal ``normals[k] = (t_y, -t_x)``.

shapely validates the outline once, at construction; every query afterwards is plain Python (one
point) or numpy (``(N, 2)`` arrays), because the field evaluates them in its hot path.

Projection onto the boundary (eq. 8 of the paper): ``rbar`` is the closest point of the boundary
``dO`` to ``p``, from outside *and* from inside. It lies either strictly inside an edge
(``on_edge``, then ``d rbar / d p = t t^T``) or on a vertex (then ``rbar`` is exactly that vertex
and ``d rbar / d p = 0`` outside the hull). The signed distance is ``+|p - rbar|`` outside,
``-|p - rbar|`` inside and 0 on the boundary.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely

__all__ = ["BoundaryPoint", "BoundaryProjection", "Hull", "HullError"]

# Relative tolerance (times the hull's size) for repeated vertices, collinear vertices and the
# origin sitting on the boundary: far above rounding noise, far below any real outline detail.
_REL_TOL = 1e-9


class HullError(ValueError):
    """A vertex list that is not a usable hull; ``reason`` says why in words."""

    def __init__(self, reason: str) -> None:
        super().__init__(f"invalid hull: {reason}")
        self.reason = reason


@dataclass(frozen=True, slots=True)
class BoundaryPoint:
    """Closest boundary point of a hull to one query point ``p`` (body frame, metres)."""

    point: tuple[float, float]
    """``rbar``: the closest point of the boundary to ``p``."""
    on_edge: bool
    """True when ``rbar`` lies strictly inside an edge, False when it is a vertex."""
    index: int
    """Edge index when ``on_edge``, else vertex index."""
    tangent: tuple[float, float] | None
    """Unit tangent (counter-clockwise) of the edge when ``on_edge``, else None."""
    normal: tuple[float, float]
    """Outward unit normal at ``rbar`` seen from ``p``: the edge normal on an edge; at a vertex,
    ``(p - rbar) / |p - rbar|`` from outside, else the bisector of the two edge normals."""
    signed_distance: float
    """``+|p - rbar|`` outside, ``-|p - rbar|`` inside, 0 on the boundary (metres)."""


@dataclass(frozen=True, slots=True, eq=False)
class BoundaryProjection:
    """Batch form of :class:`BoundaryPoint` for ``N`` query points (arrays, row ``n`` = point ``n``)."""

    point: np.ndarray
    """(N, 2) closest boundary points ``rbar``."""
    on_edge: np.ndarray
    """(N,) bool, True where ``rbar`` lies strictly inside an edge."""
    index: np.ndarray
    """(N,) int: edge index where ``on_edge``, else vertex index."""
    tangent: np.ndarray
    """(N, 2) unit edge tangent where ``on_edge``, zeros at vertices."""
    normal: np.ndarray
    """(N, 2) outward unit normal at ``rbar`` (as in :attr:`BoundaryPoint.normal`)."""
    signed_distance: np.ndarray
    """(N,) signed distance to the boundary (metres, negative inside)."""


def _as_vertex_array(vertices: Any) -> np.ndarray:
    try:
        v = np.array(vertices, dtype=float)
    except (TypeError, ValueError) as exc:
        raise HullError(f"vertices are not numbers ({exc})") from None
    if v.ndim != 2 or v.shape[1] != 2:
        raise HullError(f"vertices must have shape (K, 2), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise HullError("vertices must be finite (found NaN or inf)")
    if len(v) >= 2 and np.array_equal(v[0], v[-1]):
        v = v[:-1]  # a closed ring (shapely style): drop the repeated first vertex
    if len(v) < 3:
        raise HullError(f"need at least 3 distinct vertices, got {len(v)}")
    return v


@dataclass(frozen=True, slots=True, eq=False)
class Hull:
    """Strictly convex polygon in the barge body frame (origin = centre of mass), CCW vertices.

    Build with :meth:`from_vertices`, :meth:`rectangle` or :meth:`regular_polygon`. Construction
    validates with shapely: finite coordinates, at least 3 distinct vertices, a simple ring,
    non-zero area, strict convexity (no reflex and no 180-degree vertices) and the origin strictly
    inside (the centre of mass of a convex body is interior; it also keeps ``|rbar| > 0``, which the
    grasp term divides by). Clockwise input is reversed to counter-clockwise, keeping vertex 0 first.

    Raises:
        HullError: (a ValueError) naming the reason when the vertices do not form such a hull.
    """

    vertices: np.ndarray
    """(K, 2) counter-clockwise vertices, read-only (metres)."""
    r_max: float = field(init=False)
    """Largest vertex distance from the origin (the paper's ``r_max``, metres)."""
    perimeter: float = field(init=False)
    area: float = field(init=False)
    edge_lengths: np.ndarray = field(init=False, repr=False)
    tangents: np.ndarray = field(init=False, repr=False)
    normals: np.ndarray = field(init=False, repr=False)
    _edges: tuple[tuple[float, ...], ...] = field(init=False, repr=False)
    _next: np.ndarray = field(init=False, repr=False)
    _columns: tuple[np.ndarray, ...] = field(init=False, repr=False)
    _vertex_normals: np.ndarray = field(init=False, repr=False)
    _last: list = field(init=False, repr=False, compare=False)
    """``[(px, py, result)]``: `_project_xy`'s last point and answer (a tick projects the own point three times)."""

    def __post_init__(self) -> None:
        v = _as_vertex_array(self.vertices)
        k = len(v)
        e = np.roll(v, -1, axis=0) - v
        lengths = np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1])
        scale = float(np.max(np.abs(v))) or 1.0
        short = np.flatnonzero(lengths <= _REL_TOL * scale)
        if short.size:
            raise HullError(f"vertices {short[0]} and {(short[0] + 1) % k} coincide")
        ring = shapely.Polygon(v)
        if not ring.is_valid:
            raise HullError(f"the outline is not simple ({shapely.is_valid_reason(ring)})")
        if ring.area <= _REL_TOL * scale * scale:
            raise HullError("the outline is degenerate (zero area)")
        if ring.exterior.is_ccw is False:
            v = np.roll(v[::-1], 1, axis=0)  # reverse orientation, keep vertex 0 first
            e = np.roll(v, -1, axis=0) - v
            lengths = np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1])
        if ring.convex_hull.area > ring.area * (1.0 + _REL_TOL):
            raise HullError("the outline is not convex")
        t = e / lengths[:, None]
        turn = t[:, 0] * np.roll(t, -1, axis=0)[:, 1] - t[:, 1] * np.roll(t, -1, axis=0)[:, 0]
        flat = np.flatnonzero(turn <= _REL_TOL)
        if flat.size:
            raise HullError(
                f"vertex {(flat[0] + 1) % k} is collinear with its neighbours or reflex "
                "(the hull must be strictly convex; drop 180-degree vertices)"
            )
        n = np.column_stack((t[:, 1], -t[:, 0]))
        origin_clearance = float(np.min(v[:, 0] * n[:, 0] + v[:, 1] * n[:, 1]))  # a_k . n_k
        if origin_clearance <= _REL_TOL * scale:
            raise HullError(
                "the origin (centre of mass) must lie strictly inside the hull: give the "
                "vertices in the body frame"
            )
        vn = n + np.roll(n, 1, axis=0)  # vertex k: bisector of edges k-1 and k
        vn /= np.sqrt(vn[:, 0] * vn[:, 0] + vn[:, 1] * vn[:, 1])[:, None]
        nxt = np.roll(v, -1, axis=0)
        for arr in (v, nxt, lengths, t, n, vn):
            arr.setflags(write=False)
        radii = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])
        edges = tuple(
            (float(v[i, 0]), float(v[i, 1]), float(nxt[i, 0]), float(nxt[i, 1]),
             float(t[i, 0]), float(t[i, 1]), float(lengths[i]))
            for i in range(k)
        )
        for name, value in (
            ("vertices", v), ("r_max", float(np.max(radii))),
            ("perimeter", float(np.sum(lengths))), ("area", float(ring.area)),
            ("edge_lengths", lengths), ("tangents", t), ("normals", n),
            ("_edges", edges), ("_next", nxt), ("_vertex_normals", vn),
            # 1-D columns (vertices with vertex 0 repeated at the end): numpy gathers from 1-D
            # arrays are several times faster than row gathers from (K, 2) ones
            ("_columns", (np.append(v[:, 0], v[0, 0]), np.append(v[:, 1], v[0, 1]),
                          t[:, 0].copy(), t[:, 1].copy(), lengths)),
        ):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_last", [(math.nan, math.nan, None)])

    # ----------------------------------------------------------------- constructors
    @classmethod
    def from_vertices(cls, vertices: Any) -> Hull:
        """Validated hull from a (K, 2) vertex list in the body frame (either orientation).

        A closing vertex equal to the first (shapely ring style) is dropped.

        Raises:
            HullError: naming the reason (shape, non-finite, repeated vertex, not simple, zero
                area, not convex, collinear vertex, origin not strictly inside).
        """
        return cls(vertices)

    @classmethod
    def rectangle(cls, length: float, width: float) -> Hull:
        """Rectangle centred on the origin, ``length`` along body x and ``width`` along y (m)."""
        if not (length > 0.0 and width > 0.0):
            raise HullError(f"a rectangle needs length, width > 0, got {length!r}, {width!r}")
        a, b = 0.5 * float(length), 0.5 * float(width)
        return cls([(-a, -b), (a, -b), (a, b), (-a, b)])

    @classmethod
    def regular_polygon(cls, n: int, radius: float, rotation_rad: float = 0.0) -> Hull:
        """Regular ``n``-gon centred on the origin, vertex radius ``radius`` (m), vertex 0 at
        angle ``rotation_rad`` from body x."""
        if int(n) != n or n < 3:
            raise HullError(f"a regular polygon needs an integer n >= 3, got {n!r}")
        if not radius > 0.0:
            raise HullError(f"a regular polygon needs radius > 0, got {radius!r}")
        ang = rotation_rad + 2.0 * np.pi * np.arange(int(n)) / int(n)
        return cls(np.column_stack((radius * np.cos(ang), radius * np.sin(ang))))

    # ----------------------------------------------------------------- value semantics
    def __eq__(self, other: object) -> bool:
        return isinstance(other, Hull) and np.array_equal(self.vertices, other.vertices)

    def __hash__(self) -> int:
        return hash(self.vertices.tobytes())

    def to_shapely(self) -> shapely.Polygon:
        """The hull as a shapely Polygon (for plotting, contact geometry outside the hot path)."""
        return shapely.Polygon(self.vertices)

    # ----------------------------------------------------------------- one point (plain Python)
    def _project_xy(self, px: float, py: float) -> tuple[float, float, bool, int, float, float, float]:
        """Hot path: ``(qx, qy, on_edge, index, tx, ty, signed_distance)`` for one point.

        Per edge: the foot parameter ``s`` clipped to the segment and the squared distance to
        that foot; the first edge attaining the minimum wins (ties only on the inner medial axis,
        or at a vertex both adjacent edges reach). Then ``rbar`` is snapped to the exact vertex
        when the foot is clipped. :meth:`closest_boundary_points` does the same arithmetic.

        The answer for the last point asked is kept and returned again for the same point (equal
        and non-zero coordinates: the same bits; a zero may be -0.0, NaN never equals): a control
        tick projects the own tug three times (field, law, docking limit).
        """
        last = self._last[0]
        if px == last[0] and py == last[1] and px != 0.0 and py != 0.0:
            return last[2]
        best = math.inf
        bi = 0
        bs = 0.0
        outside = False
        edges = self._edges
        for i, (ax, ay, _, _, ex, ey, length) in enumerate(edges):
            rx = px - ax
            ry = py - ay
            if rx * ey - ry * ex > 0.0:  # (p - a) . outward normal > 0
                outside = True
            s = rx * ex + ry * ey
            sc = 0.0 if s <= 0.0 else (length if s >= length else s)
            dx = rx - sc * ex
            dy = ry - sc * ey
            dist2 = dx * dx + dy * dy
            if dist2 < best:
                best, bi, bs = dist2, i, s
        ax, ay, bx, by, tx, ty, length = edges[bi]
        if bs <= 0.0:
            qx, qy, on_edge, index = ax, ay, False, bi
        elif bs >= length:
            qx, qy, on_edge, index = bx, by, False, (bi + 1) % len(edges)
        else:
            qx, qy, on_edge, index = ax + bs * tx, ay + bs * ty, True, bi
        dx = px - qx
        dy = py - qy
        dist = math.sqrt(dx * dx + dy * dy)
        out = qx, qy, on_edge, index, tx, ty, (dist if outside else -dist)
        self._last[0] = (px, py, out)
        return out

    def closest_boundary_point(self, p: Any) -> BoundaryPoint:
        """Closest point ``rbar`` of the boundary to ``p`` (2,), with its feature and normal."""
        px, py = float(p[0]), float(p[1])
        qx, qy, on_edge, index, tx, ty, sd = self._project_xy(px, py)
        if on_edge:
            normal = (ty, -tx)
        elif sd > 0.0:
            normal = ((px - qx) / sd, (py - qy) / sd)
        else:
            vn = self._vertex_normals[index]
            normal = (float(vn[0]), float(vn[1]))
        return BoundaryPoint(
            point=(qx, qy), on_edge=on_edge, index=index,
            tangent=(tx, ty) if on_edge else None, normal=normal, signed_distance=sd,
        )

    # ----------------------------------------------------------------- batch (numpy)
    def _project_arrays(
        self, x: np.ndarray, y: np.ndarray, scratch: Callable[[str, Any], np.ndarray] | None = None
    ) -> tuple[np.ndarray, ...]:
        """Hot path, batch: ``(qx, qy, on_edge, index, tx, ty, sd)`` as (N,) arrays.

        Same arithmetic as :meth:`_project_xy`, so equal bit for bit. Written with one pass per
        edge over (N,) arrays and arithmetic instead of masked assignment (both ~5x faster in
        numpy than (N, K) temporaries or ``np.where`` on random masks), in place: with
        ``scratch(name, dtype)`` returning reusable (N,) arrays (the batch field's workspace) it
        allocates nothing, and the results live in those arrays.
        """
        n = len(x)

        def buf(name: str, dtype: Any = np.float64) -> np.ndarray:
            return np.empty(n, dtype) if scratch is None else scratch("project." + name, dtype)

        def square_sum(a: np.ndarray, b: np.ndarray) -> None:  # a = a * a + b * b
            a *= a
            b *= b
            a += b

        rx, ry, s, tmp, best, cross = (buf(k) for k in ("rx", "ry", "s", "tmp", "best", "cross"))
        idx = buf("idx", np.intp)
        closer = buf("closer", np.bool_)
        for i, (ax, ay, _, _, ex, ey, length) in enumerate(self._edges):
            np.subtract(x, ax, out=rx)
            np.subtract(y, ay, out=ry)
            # (p - a) . outward normal; p is outside iff the largest over the edges is > 0
            np.multiply(rx, ey, out=tmp)
            np.multiply(ry, ex, out=s)
            tmp -= s
            if i == 0:
                cross, tmp = tmp, cross
            else:
                np.maximum(cross, tmp, out=cross)
            np.multiply(rx, ex, out=s)
            np.multiply(ry, ey, out=tmp)
            s += tmp
            np.minimum(np.maximum(s, 0.0, out=s), length, out=s)  # (np.clip: 2x the overhead)
            np.multiply(s, ex, out=tmp)  # foot: dx = rx - sc ex, dy = ry - sc ey
            rx -= tmp
            np.multiply(s, ey, out=tmp)
            ry -= tmp
            square_sum(rx, ry)
            if i == 0:
                best, rx = rx, best
                idx.fill(0)
            else:
                np.less(rx, best, out=closer)  # strict: the first minimum wins, as in _project_xy
                np.copyto(idx, i, where=closer)
                np.minimum(best, rx, out=best)
        vx, vy, tx_all, ty_all, lengths = self._columns
        tx, ty = buf("tx"), buf("ty")
        tx_all.take(idx, out=tx, mode="clip")
        ty_all.take(idx, out=ty, mode="clip")
        vx.take(idx, out=rx, mode="clip")
        np.subtract(x, rx, out=s)  # the winner's s, recomputed with the loop's arithmetic
        s *= tx
        vy.take(idx, out=ry, mode="clip")
        np.subtract(y, ry, out=tmp)
        tmp *= ty
        s += tmp
        lo, hi, on_edge = buf("lo", np.bool_), buf("hi", np.bool_), buf("on_edge", np.bool_)
        np.less_equal(s, 0.0, out=lo)
        lengths.take(idx, out=tmp, mode="clip")
        np.greater_equal(s, tmp, out=hi)
        np.logical_not(np.logical_or(lo, hi, out=on_edge), out=on_edge)
        # rbar: a + s t on the edge, exactly a at lo, exactly the next vertex at hi (its s = 0)
        index = buf("index", np.intp)
        np.add(idx, hi, out=index)
        s *= on_edge
        qx, qy = buf("qx"), buf("qy")
        vx.take(index, out=qx, mode="clip")
        np.multiply(s, tx, out=tmp)
        qx += tmp
        vy.take(index, out=qy, mode="clip")
        np.multiply(s, ty, out=tmp)
        qy += tmp
        np.equal(index, len(self._edges), out=lo)
        np.copyto(index, 0, where=lo)
        np.subtract(x, qx, out=rx)
        np.subtract(y, qy, out=ry)
        square_sum(rx, ry)
        sd = buf("sd")
        np.sqrt(rx, out=sd)
        np.multiply(np.greater(cross, 0.0, out=lo), 2.0, out=tmp)  # 2 outside - 1
        tmp -= 1.0
        sd *= tmp
        return qx, qy, on_edge, index, tx, ty, sd

    def closest_boundary_points(self, points: Any) -> BoundaryProjection:
        """Vectorised :meth:`closest_boundary_point` for (N, 2) points; same arithmetic, so the
        results equal the one-point form bit for bit."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        x = np.ascontiguousarray(p[:, 0])
        y = np.ascontiguousarray(p[:, 1])
        qx, qy, on_edge, index, tx, ty, sd = self._project_arrays(x, y)
        return BoundaryProjection(
            point=np.column_stack((qx, qy)), on_edge=on_edge, index=index,
            tangent=np.column_stack((tx * on_edge, ty * on_edge)),
            normal=self._normals_at(x - qx, y - qy, on_edge, index, sd),
            signed_distance=sd,
        )

    def _normals_at(
        self, dx: np.ndarray, dy: np.ndarray, on_edge: np.ndarray, index: np.ndarray,
        sd: np.ndarray,
    ) -> np.ndarray:
        """(N, 2) outward normals (see :attr:`BoundaryPoint.normal`) from a projection."""
        normal = np.column_stack((self._vertex_normals[:, 0][index],
                                  self._vertex_normals[:, 1][index]))
        normal[on_edge] = self.normals[index[on_edge]]
        radial = ~on_edge & (sd > 0.0)
        if np.any(radial):
            normal[radial, 0] = dx[radial] / sd[radial]
            normal[radial, 1] = dy[radial] / sd[radial]
        return normal

    # ----------------------------------------------------------------- either form
    def signed_distance(self, p: Any) -> float | np.ndarray:
        """Signed distance to the boundary: + outside, - inside (m). (2,) -> float, (N, 2) -> (N,)."""
        a = np.asarray(p, dtype=float)
        if a.ndim == 1:
            return self._project_xy(float(a[0]), float(a[1]))[6]
        return self.closest_boundary_points(a).signed_distance

    def distance(self, p: Any) -> float | np.ndarray:
        """Distance to the closed hull, ``d(p, O)``: 0 inside (m). (2,) -> float, (N, 2) -> (N,)."""
        sd = self.signed_distance(p)
        return max(sd, 0.0) if isinstance(sd, float) else np.maximum(sd, 0.0)

    def contains(self, p: Any) -> bool | np.ndarray:
        """True where ``p`` is in the closed hull (boundary included). (2,) -> bool, (N, 2) -> (N,)."""
        a = np.asarray(p, dtype=float)
        pts = a.reshape(-1, 2)
        h = (pts[:, 0:1] - self.vertices[:, 0]) * self.tangents[:, 1] - (
            pts[:, 1:2] - self.vertices[:, 1]
        ) * self.tangents[:, 0]
        inside = np.all(h <= 0.0, axis=1)
        return bool(inside[0]) if a.ndim == 1 else inside

    def outward_normal(self, p: Any) -> np.ndarray:
        """Outward unit normal at the closest boundary point (see :attr:`BoundaryPoint.normal`):
        the gradient of the signed distance wherever that is differentiable. (2,) or (N, 2)."""
        a = np.asarray(p, dtype=float)
        n = self.closest_boundary_points(a.reshape(-1, 2)).normal
        return n[0] if a.ndim == 1 else n
