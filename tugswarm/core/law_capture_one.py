"""The ``capture`` law for one robot on Python floats: what a tug's daemon evaluates every control period.

:meth:`CaptureLaw.velocities <tugswarm.core.law_capture.CaptureLaw.velocities>` plans every row of a batch
with a few hundred small numpy calls (milliseconds for a handful of robots). A daemon needs one row, its own,
and robot ``i``'s row depends only on its own position and on the neighbours within ``neighbour_range``
(the law is decentralised): :func:`capture_velocity_of_one` is that row, the same arithmetic step by step
(``law_capture.py``'s :meth:`~tugswarm.core.law_capture.CaptureLaw.plan` and ``safety_filter``,
``law_capture_arcs.py``'s arc geometry) on Python floats, so it equals row 0 of the batch to round-off
(``tests/core/test_law_capture_one.py`` checks it on random and edge-case scenes; any change to the batch
law must be made here too, or that test fails and says where the two forms part).

Row 0 is the own robot: it is never attached, no neighbour precedes it in a tie of the order ``(e_j, j)``,
and its robot number is ``law.own_index`` (a daemon's tug: its index in the fleet config), 0 when None: it
sweeps counter-clockwise when blind if that number is even, clockwise if odd (with ``sweep_by_parity``). Pure: math and bisect only, plus
:class:`~tugswarm.core.geometry.Hull`'s one-point projection.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from itertools import chain
from typing import TYPE_CHECKING, Any

from tugswarm.core.field_params import FieldParams
from tugswarm.core.geometry import Hull
from tugswarm.core.law_capture_arcs import END_SLACK_M, KEEP_EPS_S, VALUE_TIE, edge_starts

if TYPE_CHECKING:
    from tugswarm.core.law_capture import CaptureLaw

__all__ = ["capture_announcement_of_one", "capture_steer_of_one", "capture_velocity_of_one"]

_BIG = 1e300  # as law_capture._BIG: "no landing point known: keep circulating"
_TWO_PI = 2.0 * math.pi


class _Geom:
    """A hull's arrays as Python lists (per-element numpy indexing costs more than the arithmetic)."""

    __slots__ = ("k", "perimeter", "vx", "vy", "tx", "ty", "nx", "ny", "vnx", "vny", "lengths", "starts")

    def __init__(self, hull: Hull) -> None:
        self.k = len(hull.vertices)
        self.perimeter = hull.perimeter
        self.vx, self.vy = hull.vertices[:, 0].tolist(), hull.vertices[:, 1].tolist()
        self.tx, self.ty = hull.tangents[:, 0].tolist(), hull.tangents[:, 1].tolist()
        self.nx, self.ny = hull.normals[:, 0].tolist(), hull.normals[:, 1].tolist()
        vn = hull._vertex_normals  # noqa: SLF001 (the same numbers the batch projection uses)
        self.vnx, self.vny = vn[:, 0].tolist(), vn[:, 1].tolist()
        self.lengths = hull.edge_lengths.tolist()
        self.starts = edge_starts(hull).tolist()  # numpy's cumsum: the batch's very numbers


_GEOMS: dict[int, tuple[Hull, _Geom]] = {}


def _geom(hull: Hull) -> _Geom:
    hit = _GEOMS.get(id(hull))
    if hit is not None and hit[0] is hull:
        return hit[1]
    if len(_GEOMS) > 32:  # a daemon has one hull; studies build a few
        _GEOMS.clear()
    g = _Geom(hull)
    _GEOMS[id(hull)] = (hull, g)  # the hull is kept alive with its entry, so its id is not reused
    return g


def _project(hull: Hull, g: _Geom, px: float, py: float) -> tuple[float, float, bool, float, float, float, int, float, float]:
    """``(qx, qy, on_edge, nx, ny, sd, edge, offset, s)``: projection, outward normal (as the batch's
    ``_normals_at``), signed distance, and arc coordinates (as ``arc_coordinates``)."""
    qx, qy, on_edge, k, _, _, sd = hull._project_xy(px, py)  # noqa: SLF001 (bit-equal to the batch form)
    if on_edge:
        nx, ny = g.nx[k], g.ny[k]
        offset = (qx - g.vx[k]) * g.tx[k] + (qy - g.vy[k]) * g.ty[k]
        offset = min(max(offset, 0.0), g.lengths[k])
    else:
        if sd > 0.0:
            nx, ny = (px - qx) / sd, (py - qy) / sd
        else:
            nx, ny = g.vnx[k], g.vny[k]
        offset = 0.0
    return qx, qy, on_edge, nx, ny, sd, k, offset, g.starts[k] + offset


def _boundary_at(g: _Geom, s: float) -> tuple[float, float, int, float]:
    """``(x, y, edge, offset)`` of the boundary at arc coordinate ``s`` (``boundary_at``)."""
    s = s % g.perimeter  # np.mod's semantics for floats
    k = min(max(bisect_right(g.starts, s) - 1, 0), g.k - 1)
    offset = min(s - g.starts[k], g.lengths[k])
    return g.vx[k] + offset * g.tx[k], g.vy[k] + offset * g.ty[k], k, offset


def _half_widths(g: _Geom, edge: int, offset: float, px: float, py: float, radius: float) -> tuple[float, float]:
    """``(ahead, behind)`` of ``blocked_half_widths`` for one boundary point."""
    kk, lengths = g.k, g.lengths
    out = []
    for direction in (1, -1):
        rem = lengths[edge] - offset if direction > 0 else offset
        if rem >= radius:
            out.append(radius)
            continue
        width = None
        k = edge
        for _ in range(kk):
            k = (k + direction) % kk
            a = k if direction > 0 else (k + 1) % kk
            dx, dy = g.tx[k] * direction, g.ty[k] * direction
            wx, wy = g.vx[a] - px, g.vy[a] - py
            wd = wx * dx + wy * dy
            disc = wd * wd - (wx * wx + wy * wy) + radius * radius
            tau = -wd + math.sqrt(max(disc, 0.0))
            if disc >= 0.0 and tau <= lengths[k]:
                width = rem + max(tau, 0.0)
                break
            rem = rem + lengths[k]
        out.append(rem if width is None else width)
    return out[0], out[1]


def _drop(sd: float, rho: float, height: float) -> float:
    return max(abs(sd - rho), abs(sd - rho - height))


def _within(g: _Geom, nx: float, ny: float, sd: float, s: float, arc: float, direction: int, rho: float,
            height: float, reach: float) -> bool:
    """``law_capture_arcs._within`` for one robot."""
    _, _, k_far, _ = _boundary_at(g, s + direction * max(arc - 1e-9, 0.0))
    fx, fy = g.nx[k_far], g.ny[k_far]
    turn = math.atan2(nx * fy - ny * fx, nx * fx + ny * fy)
    theta = (direction * turn) % _TWO_PI
    along = arc + max(sd, 0.0) * theta
    drop = _drop(sd, rho, height)
    return along * along + drop * drop <= reach * reach


def _within_via_vertex(g: _Geom, nx: float, ny: float, sd: float, s: float, arc: float, direction: int,
                       rho: float, height: float, reach: float) -> bool:
    """``law_capture_arcs._within_via_vertex`` for one robot."""
    kk = g.k
    s = s % g.perimeter
    k = min(max(bisect_right(g.starts, s) - 1, 0), kk - 1)
    offset = s - g.starts[k]
    if direction > 0:
        if offset <= 0.0:
            v_idx, to_v = k, 0.0
        else:
            v_idx, to_v = (k + 1) % kk, g.lengths[k] - offset
        after = v_idx
        v2_idx = after2 = (v_idx + 1) % kk
    else:
        v_idx, to_v, after = k, offset, (k - 1) % kk
        v2_idx, after2 = after, (after - 1) % kk
    if not (arc > to_v and sd > 0.0):
        return False
    bx, by, _, _ = _boundary_at(g, s)
    lift = max(sd, 0.0)
    rx, ry = bx + lift * nx, by + lift * ny
    r_v = math.hypot(rx - g.vx[v_idx], ry - g.vy[v_idx])
    past = max(arc - to_v, 0.0)
    h = rho + height
    length = g.lengths[after]
    if past <= length:
        v_q = math.sqrt(past * past + h * h)
    else:  # past the second vertex too (law_capture_arcs._within_via_vertex)
        past2 = past - length
        r_v2 = math.hypot(rx - g.vx[v2_idx], ry - g.vy[v2_idx])
        v_q2 = math.sqrt(past2 * past2 + h * h) if past2 <= g.lengths[after2] else past2 + h
        v_q = max(math.sqrt(length * length + h * h), r_v2 + v_q2 - r_v)
    drop = _drop(sd, rho, height)
    m = min(arc, to_v)
    before = math.sqrt(m * m + drop * drop)
    return max(before, r_v + v_q) <= reach


def _sees_blockers(g: _Geom, nx: float, ny: float, sd: float, s: float, x: float, direction: int, radius: float,
                   rho: float, height: float, reach: float) -> bool:
    """``law_capture_arcs.sees_blockers`` for one robot."""
    px, py, edge, offset = _boundary_at(g, s + x)
    ahead, behind = _half_widths(g, edge, offset, px, py, radius)
    far, near = (ahead, behind) if direction > 0 else (behind, ahead)
    arc = abs(x) + far
    if not (_within(g, nx, ny, sd, s, arc, direction, rho, height, reach)
            or _within_via_vertex(g, nx, ny, sd, s, arc, direction, rho, height, reach)):
        return False
    pnx, pny = g.nx[edge], g.ny[edge]
    return (_within(g, pnx, pny, sd, s + x, near, -direction, rho, height, reach)
            or _within_via_vertex(g, pnx, pny, sd, s + x, near, -direction, rho, height, reach))


def _angle(ax: float, ay: float, bx: float, by: float) -> float:
    return math.atan2(ax * by - ay * bx, ax * bx + ay * by)


def _better_vertex(g: _Geom, s: float, delta: float, stretch: tuple[float, float], reach: float,
                   gain: float, sight: tuple[float, float, float, float, float, float]) -> float:
    """``CaptureLaw._better_vertex`` for one robot: the best vertex strictly inside the landing stretch
    ``(a, b)`` and within ``reach`` of arc, if its ``|rbar|`` beats the landing point's by more than ``gain``
    and the robot verifies it; ``sight`` = ``(n_x, n_y, sd, D, rho, height)`` for ``_sees_blockers``."""
    a, b = stretch
    perimeter = g.perimeter
    bx, by, _, _ = _boundary_at(g, s + delta)
    floor = math.hypot(bx, by) * (1.0 + gain)
    better = []
    for k in range(g.k):
        rel = (g.starts[k] - s + 0.5 * perimeter) % perimeter - 0.5 * perimeter
        value = math.hypot(g.vx[k], g.vy[k])
        if a < rel < b and abs(rel) <= reach and value > floor:
            better.append((-value, abs(rel), k, rel))
    nx, ny, sd, radius, rho, height = sight
    for _, _, _, x in sorted(better):  # the highest verified vertex; of equal ones the nearest, then the first
        if _sees_blockers(g, nx, ny, sd, s, x, +1 if x >= 0.0 else -1, radius, rho, height, reach):
            return x
    return delta


def _corner_turn(g: _Geom, s: float, delta: float, nx: float, ny: float, on_edge: bool) -> float:
    """``CaptureLaw._corner_turn`` for one robot: the turn [rad] still to make round a vertex landing point."""
    if not abs(delta) < _BIG:
        return 0.0
    perimeter = g.perimeter
    target = (s + delta) % perimeter
    k, gap = 0, math.inf
    for i in range(g.k):
        d = abs((target - g.starts[i] + 0.5 * perimeter) % perimeter - 0.5 * perimeter)
        if d < gap:  # argmin: the first of equal gaps
            k, gap = i, d
    if not gap < 1e-9:
        return 0.0
    kin = (k - 1) % g.k
    n_in_x, n_in_y, n_out_x, n_out_y = g.nx[kin], g.ny[kin], g.nx[k], g.ny[k]
    width = _angle(n_in_x, n_in_y, n_out_x, n_out_y)
    vx, vy = g.vx[k], g.vy[k]
    vn = math.hypot(vx, vy)
    vn = vn if vn > 0.0 else 1.0
    best = min(max(_angle(n_in_x, n_in_y, vx / vn, vy / vn), 0.0), width)
    if not on_edge and delta == 0.0:
        arrive = _angle(n_in_x, n_in_y, nx, ny)
    else:
        arrive = 0.0 if delta > 0.0 else width
    return best - min(max(arrive, 0.0), width)


def _sign(v: float) -> float:
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else v)


def _hop(arcs: list[tuple[float, float]], x: float, right: bool) -> float:
    """``law_capture_arcs.hop_over_arcs`` for one robot: from ``x`` over the chained open arcs to a free point."""
    for _ in range(len(arcs) + 1):
        ends = [hi if right else lo for lo, hi in arcs if lo < x < hi]
        if not ends:
            break
        x = max(x, max(ends)) if right else min(x, min(ends))
    return x


def _inputs(own: Any, neighbours: Any, neighbours_attached: Any) -> tuple[float, float, list[tuple[float, float]], list[bool]]:
    px, py = float(own[0]), float(own[1])
    nbrs = [(float(a), float(b)) for a, b in (neighbours.tolist() if hasattr(neighbours, "tolist") else neighbours)]
    flags = [bool(f) for f in (neighbours_attached.tolist() if hasattr(neighbours_attached, "tolist")
                               else neighbours_attached)]
    if not (math.isfinite(px) and math.isfinite(py) and all(map(math.isfinite, chain.from_iterable(nbrs)))):
        raise ValueError("positions: must be finite (found NaN or inf)")
    if len(flags) != len(nbrs):
        raise ValueError(f"neighbours_attached: {len(flags)} flags for {len(nbrs)} neighbours")
    return px, py, nbrs, flags


def capture_announcement_of_one(law: CaptureLaw, own: Any, neighbours: Any, neighbours_attached: Any,
                                hull: Hull, params: FieldParams, announcements: Any = None
                                ) -> tuple[float | None, float | None, float | None, float | None]:
    """Row 0 of ``law_capture_relay.announce(law, vstack([own, neighbours]), [True, *neighbours_attached], ...,
    heard)``.

    What the attached robot at ``own`` announces from its own view: ``(ccw, cw, hint_ccw, hint_cw)``, the
    arc coordinates [m] of the nearest free landing points counter-clockwise and clockwise of it that it
    verifies, None where it verifies none, and on a side it verifies none of, with ``law.gap_hints``, the
    nearest point an attached neighbour beyond it announced or hinted on that side (``announcements``: per
    neighbour what it announced, as for :func:`capture_steer_of_one`; ``law_capture_relay.chain_hints``).
    Raises as :func:`capture_velocity_of_one`.
    """
    g = _geom(hull)
    rho = params.robot_radius
    _, landing, _, claim = law.spacing(params)
    perimeter = g.perimeter
    px, py, nbrs, flags = _inputs(own, neighbours, neighbours_attached)
    q0x, q0y, _, n0x, n0y, sd, edge0, offset0, s0 = _project(hull, g, px, py)
    ahead0, behind0 = _half_widths(g, edge0, offset0, q0x, q0y, landing)
    if announcements is not None and len(announcements) != len(nbrs):
        raise ValueError(f"announcements: {len(announcements)} for {len(nbrs)} neighbours")
    arcs = []
    chained: list[tuple[float, tuple[float | None, ...]]] = []  # (rel, announcement) of attached neighbours in range
    two_rho, ds = 2.0 * rho, params.ds
    for m, ((xj, yj), att_j) in enumerate(zip(nbrs, flags)):
        dx, dy = px - xj, py - yj
        if not math.sqrt(dx * dx + dy * dy) - two_rho < ds:
            continue
        qx, qy, _, _, _, sd_j, edge, offset, s_j = _project(hull, g, xj, yj)
        if att_j or sd_j - rho < claim:
            ahead, behind = _half_widths(g, edge, offset, qx, qy, landing)
            rel = (s_j - s0 + 0.5 * perimeter) % perimeter - 0.5 * perimeter
            arcs.append((rel - behind, rel + ahead))
            if att_j and announcements is not None:
                chained.append((rel, tuple(announcements[m])))
    height = law.verify_slack * claim
    reach = params.neighbour_range
    out: list[float | None] = []
    for x0, direction in ((ahead0, +1), (-behind0, -1)):
        x = _hop(arcs, x0, direction > 0)
        seen = _sees_blockers(g, n0x, n0y, sd, s0, x, direction, landing, rho, height, reach)
        out.append((s0 + x) % perimeter if seen else None)
    hints: list[float | None] = [None, None]
    if law.gap_hints:
        for side, up in enumerate((True, False)):
            if out[side] is not None:
                continue
            best = math.inf
            for rel, said in chained:
                point = _heard_point(said, side)
                if point is None or not (rel > 0.0 if up else rel < 0.0):
                    continue
                dist = _travelled(s0, point, perimeter, up)
                if dist > abs(rel):
                    best = min(best, dist)
            if math.isfinite(best):
                hints[side] = (s0 + best) % perimeter if up else (s0 - best) % perimeter
    return out[0], out[1], hints[0], hints[1]


def _heard_point(said: tuple[float | None, ...], side: int) -> float | None:
    """A neighbour's verified point on ``side`` (0: counter-clockwise, 1: clockwise), else its hint there."""
    point = said[side]
    return said[2 + side] if point is None and len(said) > 2 else point


def _hint_distances(s0: float, perimeter: float, heard: list[tuple[float | None, ...]]) -> tuple[float, float]:
    """``law_capture_relay.hint_distances`` for one robot: ``(counter-clockwise, clockwise)``, inf for none."""
    dist = [math.inf, math.inf]
    for said in heard:
        for side in (0, 1):
            point = _heard_point(said, side)
            if point is not None:
                dist[side] = min(dist[side], _travelled(s0, point, perimeter, side == 0))
    return dist[0], dist[1]


def _hint_side(d_ccw: float, d_cw: float) -> float:
    """``law_capture_relay.hint_sides`` for one robot, from its `_hint_distances`: +1 / -1 / 0."""
    if math.isinf(d_ccw) and math.isinf(d_cw):
        return 0.0
    return 1.0 if d_ccw <= d_cw else -1.0


def _travelled(s_from: float, point: float, perimeter: float, up: bool) -> float:
    """``law_capture_relay._travelled`` on floats: the arc [m] from ``s_from`` to ``point`` going
    counter-clockwise (``up``) or clockwise."""
    return (point - s_from) % perimeter if up else (s_from - point) % perimeter


def _relayed(s0: float, perimeter: float, heard: list[tuple[float | None, float | None]],
             arcs: list[tuple[float, float]], hop: bool, side: float, value_of: Any = None,
             pick_gain: float = 0.0) -> float | None:
    """``law_capture_relay.relayed_offsets`` for one robot: the nearest announced point free in its view
    (with ``hop``, a taken one moved on past the arcs it sees, in the direction it was announced); with
    ``value_of`` (offset -> ``|rbar|``) the most valuable one instead where it beats the nearest one's value
    by more than ``pick_gain`` (``relayed_offsets``' ``pick_gain``)."""
    free: list[float] = []
    for pair in heard:
        for up, s_ann in zip((True, False), pair):
            if s_ann is None:
                continue
            x = (s_ann - s0 + 0.5 * perimeter) % perimeter - 0.5 * perimeter
            for _ in range(len(arcs) + 1 if hop else 0):
                ends = [hi if up else lo for lo, hi in arcs if lo + END_SLACK_M < x < hi - END_SLACK_M]
                if not ends:
                    break
                x = max(x, max(ends)) if up else min(x, min(ends))
            if any(lo + END_SLACK_M < x < hi - END_SLACK_M for lo, hi in arcs):
                continue
            if side != 0.0 and x != 0.0 and _sign(x) != side:  # in the lane: the own sweep side only
                continue
            free.append(x)
    nearest = _nearest(free)
    if value_of is None or nearest is None:
        return nearest
    values = [value_of(x) for x in free]
    top = max(values)
    valuable = _nearest([x for x, v in zip(free, values) if v >= top - VALUE_TIE])
    return valuable if valuable is not None and value_of(valuable) > value_of(nearest) * (1.0 + pick_gain) else nearest


def _nearest(offsets: list[float]) -> float | None:
    """The offset nearest to 0 (of two at the same distance either way, the counter-clockwise one)."""
    best: float | None = None
    for x in offsets:
        if best is None or abs(x) < abs(best) or (abs(x) == abs(best) and x > best):
            best = x
    return best


def capture_velocity_of_one(law: CaptureLaw, own: Any, neighbours: Any, neighbours_attached: Any,
                            hull: Hull, params: FieldParams, trace: dict[str, Any] | None = None,
                            announcements: Any = None) -> tuple[float, float]:
    """Row 0 of ``law.velocities(vstack([own, neighbours]), [False, *neighbours_attached], hull, params)``:
    :func:`capture_steer_of_one`'s velocity, nothing kept."""
    return capture_steer_of_one(law, own, neighbours, neighbours_attached, hull, params, trace, announcements)[0]


def capture_steer_of_one(law: CaptureLaw, own: Any, neighbours: Any, neighbours_attached: Any,
                         hull: Hull, params: FieldParams, trace: dict[str, Any] | None = None,
                         announcements: Any = None, kept: tuple[float, bool, float, float, float] | None = None,
                         t_s: float = 0.0) -> tuple[tuple[float, float], tuple[float, bool, float, float, float] | None]:
    """Row 0 of ``law.steer(vstack([own, neighbours]), [False, *neighbours_attached], hull, params, ...)``.

    Args:
        law: the capture law (its options).
        own: (2,) the free robot's position [m], barge body frame.
        neighbours: (M, 2) the other robots' positions [m]; ``neighbours_attached`` (M,) their attached flags.
        hull, params: as for the batch.
        trace: if given, filled with the intermediate values that :class:`~tugswarm.core.law_capture.Plan`
            holds for row 0 (``s``, ``clearance``, ``free_here``, ``x_right``, ``x_left``, ``delta``,
            ``nominal``; ``verified_right`` and ``verified_left`` when blocked), ``yielded`` and
            ``relayed``, so a test can say where the two forms part.
        announcements: None, or per neighbour ``(ccw, cw)`` or ``(ccw, cw, hint_ccw, hint_cw)``, the arc
            coordinates it announced (None for none; the hints: ``law.gap_hints``): the batch's
            ``announcements`` rows 1..M (``law_capture_relay.Announcements``). Heard only with
            ``law.relay``, from neighbours within range.
        kept, t_s: with ``law.relay_keep``, what the robot kept from the previous step, ``(s, up, heard_s,
            sweep, sweep_s)`` (``law_capture_relay.KeptPoints`` row 0; ``s`` NaN when only the sweep direction
            is kept; a 4-tuple of session 8 reads as ``sweep_s = -inf``) or None, and the time now [s].

    Returns:
        ``((u_x, u_y), kept)``: the velocity [m/s] and what to keep for the next step (None when the
        robot is steered by no relayed point and remembers no sweep direction, or without
        ``law.relay_keep``).

    Raises:
        ValueError: naming ``positions`` when a coordinate is not finite (as the batch's pair search), or
            ``neighbours_attached`` when it does not have one flag per neighbour.
    """
    g = _geom(hull)
    rho = params.robot_radius
    c_safe, landing, lane, claim = law.spacing(params)
    perimeter = g.perimeter
    px, py, nbrs, flags = _inputs(own, neighbours, neighbours_attached)
    if announcements is not None and len(announcements) != len(nbrs):
        raise ValueError(f"announcements: {len(announcements)} for {len(nbrs)} neighbours")

    q0x, q0y, on_edge0, n0x, n0y, sd, edge0, offset0, s0 = _project(hull, g, px, py)
    e = sd - rho

    # neighbours within range, in row order: (n_x, n_y, clearance, attached, e_j, projection)
    near: list[tuple[float, float, float, bool, float, tuple[float, ...]]] = []
    two_rho, ds = 2.0 * rho, params.ds
    heard: list[tuple[float | None, float | None]] = []
    for m, ((xj, yj), att_j) in enumerate(zip(nbrs, flags)):
        dx, dy = px - xj, py - yj
        dist = math.sqrt(dx * dx + dy * dy)
        if not dist - two_rho < ds:
            continue
        if announcements is not None and law.relay:
            heard.append(announcements[m])
        ux, uy = (dx / dist, dy / dist) if dist > 0.0 else (0.0, 0.0)
        proj = _project(hull, g, xj, yj)
        near.append((ux, uy, dist - two_rho, att_j, proj[5] - rho, proj))

    # blocked arcs seen, relative to the own projection; nearest free points both ways
    arcs = []
    for _, _, _, att_j, e_j, (qx, qy, _, _, _, _, edge, offset, s_j) in near:
        if att_j or (e_j < claim and e_j < e):
            ahead, behind = _half_widths(g, edge, offset, qx, qy, landing)
            rel = (s_j - s0 + 0.5 * perimeter) % perimeter - 0.5 * perimeter
            arcs.append((rel - behind, rel + ahead))
    x_right, x_left = _hop(arcs, 0.0, True), _hop(arcs, 0.0, False)
    free_here = x_right == 0.0 and x_left == 0.0

    next_right = min((lo for lo, _ in arcs if lo >= 0.0), default=math.inf)
    next_left = max((hi for _, hi in arcs if hi <= 0.0), default=-math.inf)
    relayed = False
    kept_point: tuple[float, bool, float] | None = None  # the relayed point steered by: (s, up, heard_s)
    remember = law.relay and law.relay_keep and law.sweep_memory
    way = kept[3] if remember and kept is not None and len(kept) > 3 else 0.0  # law.sweep_memory
    since = kept[4] if kept is not None and len(kept) > 4 else -math.inf  # when a point or hint that way was heard
    hint, heard_ccw, heard_cw = 0.0, False, False
    if law.relay and law.gap_hints and heard:
        d_ccw, d_cw = _hint_distances(s0, perimeter, heard)
        heard_ccw, heard_cw = not math.isinf(d_ccw), not math.isinf(d_cw)
        hint = _hint_side(d_ccw, d_cw)
        if (remember and kept is not None and law.hint_hold_s is not None and way != 0.0 and hint != 0.0
                and hint != way and not (heard_ccw if way > 0.0 else heard_cw) and t_s - since < law.hint_hold_s):
            hint = way  # law_capture.CaptureLaw.hint_hold_s: the chain's hint on the way kept blinked
    stretch: tuple[float, float] | None = None  # the landing stretch (law_capture.CaptureLaw._better_vertex)
    if free_here:  # grasp ascent on a free stretch; vertices are the maxima of |rbar|
        sigma = _sign(q0x * g.tx[edge0] + q0y * g.ty[edge0]) if on_edge0 else 0.0
        stretch = (next_left, next_right)
        to_vertex = g.lengths[edge0] - offset0 if sigma > 0 else offset0
        delta = sigma * min(to_vertex, next_right if sigma > 0 else -next_left)
    else:  # blocked: nearest verified free end, else the nearer end seen or the own sweep (counter-clockwise)
        height = law.verify_slack * claim
        reach = params.neighbour_range
        ok_r = _sees_blockers(g, n0x, n0y, sd, s0, x_right, +1, landing, rho, height, reach)
        ok_l = _sees_blockers(g, n0x, n0y, sd, s0, x_left, -1, landing, rho, height, reach)
        if ok_r and (not ok_l or x_right <= -x_left):
            delta = x_right
            stretch = (x_right, min((lo for lo, _ in arcs if lo >= x_right), default=math.inf))
        elif ok_l:
            delta = x_left
            stretch = (max((hi for _, hi in arcs if hi <= x_left), default=-math.inf), x_left)
        else:
            number = 0 if law.own_index is None else law.own_index
            sweep = -_BIG if law.sweep_by_parity and number % 2 == 1 else _BIG  # counter-clockwise if even
            if way != 0.0:  # the way the last relayed point or hint lay
                sweep = math.copysign(_BIG, way)
            if hint != 0.0:  # towards the nearer far gap heard of
                sweep = math.copysign(_BIG, hint)
            side = 0.0 if e > law.approach_height * lane or not law.relay_own_side else _sign(sweep)
            by_value = law.relay_pick == "value"

            def value_of(x: float) -> float:
                bx, by, _, _ = _boundary_at(g, s0 + x)
                return math.hypot(bx, by)

            relay = (_relayed(s0, perimeter, heard, arcs, law.relay_hop, side, value_of if by_value else None,
                              law.relay_pick_gain) if heard else None)
            last_heard = t_s
            if (law.relay and law.relay_keep and kept is not None and math.isfinite(kept[0])
                    and t_s - kept[2] < law.relay_keep_s - KEEP_EPS_S):
                last = _relayed(s0, perimeter, [(kept[0], None) if kept[1] else (None, kept[0])], arcs, True, side)
                if last is not None and relay is not None:  # still the nearest (the most valuable), not heard again
                    still = (value_of(last) >= value_of(relay) - VALUE_TIE if by_value
                             else abs(last) < abs(relay) - END_SLACK_M)
                    if still and not abs(last - relay) <= END_SLACK_M:
                        relay, last_heard = last, kept[2]
                elif last is not None:
                    relay, last_heard = last, kept[2]  # the point steered by last step, nothing heard
            if relay is not None:  # one hop: a neighbour's verified free point (law_capture_relay.py)
                delta, relayed = relay, True
                if law.relay_keep:
                    kept_point = ((s0 + relay) % perimeter, relay >= 0.0, last_heard)
            elif e > law.approach_height * lane:
                delta = x_right if x_right <= -x_left else x_left
            else:  # the own sweep
                delta = sweep
    if remember:  # law_capture.CaptureLaw.sweep_memory: the relayed point's side, else the hint's, else as before
        way = _sign(delta) if relayed and delta != 0.0 else hint if hint != 0.0 else way
    if relayed or (heard_ccw if way > 0.0 else heard_cw if way < 0.0 else False):
        since = t_s  # a point or hint heard the way the robot goes (hint_hold_s)
    kept_now: tuple[float, bool, float, float, float] | None = None
    if kept_point is not None:
        kept_now = (*kept_point, way if remember else 0.0, since)
    elif remember and way != 0.0:
        kept_now = (math.nan, False, 0.0, way, since)
    if stretch is not None and law.vertex_gain is not None and not math.isinf(delta):
        delta = _better_vertex(g, s0, delta, stretch, params.neighbour_range, law.vertex_gain,
                               (n0x, n0y, sd, landing, rho, law.verify_slack * claim))
    if math.isinf(delta):
        delta = math.copysign(_BIG, delta)
    reach_delta = delta
    if law.corner_steer and rho > 0.0:
        reach_delta = delta + rho * _corner_turn(g, s0, delta, n0x, n0y, on_edge0)

    # nominal: to the lane point above the landing point, down the funnel near it
    aim = _sign(reach_delta) * max(abs(reach_delta) - law.landing_tolerance * params.dmin, 0.0)
    step = min(max(aim, -lane), lane)
    e_ref = lane * min(1.0, abs(aim) / (law.funnel * lane))
    wx = step * -n0y - (e - e_ref) * n0x
    wy = step * n0x - (e - e_ref) * n0y
    wn = math.hypot(wx, wy)
    speed = max(law.gain_per_s * wn, law.dock_speed_mps)
    if law.speed_limit_mps is not None:
        speed = min(speed, law.speed_limit_mps)
    ux0, uy0 = (wx * (speed / wn), wy * (speed / wn)) if wn > 0.0 else (0.0, 0.0)
    pressed = False
    if law.yield_margin > 0.0:  # right of way: back off (away and outwards) from a free robot ahead
        margin = law.yield_margin * (params.dmin + 2.0 * rho)
        bx, by = n0x, n0y
        for nx, ny, clear, att_j, e_j, _ in near:
            if not att_j and e_j < e and clear < c_safe + margin and nx * ux0 + ny * uy0 < 0.0:
                bx, by, pressed = bx + nx, by + ny, True
        if pressed:
            bn = math.hypot(bx, by)
            bn = bn if bn > 0.0 else 1.0
            scale = law.gain_per_s * margin
            ux0, uy0 = bx / bn * scale, by / bn * scale

    if trace is not None:
        trace.update(s=s0, clearance=e, free_here=free_here, x_right=x_right, x_left=x_left, delta=delta,
                     nominal=(ux0, uy0), yielded=law.yield_margin > 0.0 and pressed,
                     relayed=relayed, kept=kept_now)
        if not free_here:
            trace.update(verified_right=ok_r, verified_left=ok_l)
    # the safety half-planes a . u >= b, in the batch's order: neighbours, hull, workspace wall
    alpha = law.alpha_per_s
    cons = [(nx, ny, -alpha * (1.0 if att_j else 0.5) * (clear - c_safe)) for nx, ny, clear, att_j, _, _ in near]
    cons.append((n0x, n0y, -(alpha * max(e, 0.0) + law.dock_speed_mps)))
    rn = math.hypot(px, py)
    rd = rn if rn > 0.0 else 1.0
    cons.append((-px / rd, -py / rd, -alpha * max(params.workspace_radius - rn - rho, 0.0)))
    ux, uy = _safety_filter(ux0, uy0, cons, law.passes)
    if law.speed_limit_mps is not None:
        sp = math.hypot(ux, uy)
        if sp > law.speed_limit_mps:
            f = law.speed_limit_mps / sp
            ux, uy = ux * f, uy * f
    return (ux, uy), kept_now


def _safety_filter(ux: float, uy: float, cons: list[tuple[float, float, float]], passes: int) -> tuple[float, float]:
    """``law_capture.safety_filter`` for one robot: exact QP by enumeration (cyclic projection as the
    fallback), then the exact scale-back."""
    for ax, ay, b in cons:
        if ax * ux + ay * uy < b:
            found = _exact_qp(ux, uy, cons)
            if found is None:  # the batch's fallback (computed there for every hard row, used only here)
                for _ in range(passes):
                    for ax, ay, b in cons:
                        fix = max(b - (ax * ux + ay * uy), 0.0)
                        ux, uy = ux + fix * ax, uy + fix * ay
            else:
                ux, uy = found
            break
    lam = 1.0
    for ax, ay, b in cons:
        dot = ax * ux + ay * uy
        if dot < b - 1e-12:  # dot may be 0 (a neighbour exactly on top): then b > 0, numpy's b / dot = +-inf
            lam = min(lam, b / dot if dot != 0.0 else math.copysign(math.inf, dot))
    lam = min(max(lam, 0.0), 1.0)
    return ux * lam, uy * lam


def _exact_qp(u0x: float, u0y: float, cons: list[tuple[float, float, float]]) -> tuple[float, float] | None:
    """``law_capture._exact_qp`` for one robot: the same candidates in the same order, the first cheapest
    feasible one (None: none is feasible, the caller falls back)."""
    reach = math.hypot(u0x, u0y) + 1e-12
    live = []
    for ax, ay, b in cons:
        gap = b - (ax * u0x + ay * u0y)
        if -gap <= reach:
            live.append((ax, ay, b, gap))
    cands = [(u0x, u0y)]
    cands += [(u0x + max(gap, 0.0) * ax, u0y + max(gap, 0.0) * ay) for ax, ay, _, gap in live]
    for i, (a1x, a1y, b1, _) in enumerate(live):
        for a2x, a2y, b2, _ in live[i + 1:]:
            det = a1x * a2y - a1y * a2x
            if abs(det) > 1e-12:
                cands.append(((b1 * a2y - b2 * a1y) / det, (a1x * b2 - a2x * b1) / det))
    # argmin's answer: the feasible candidate of least cost, the first of equal ones; so try them by (cost, order)
    costs = []
    for i, (cx, cy) in enumerate(cands):
        dx, dy = cx - u0x, cy - u0y
        cost = dx * dx + dy * dy
        if math.isfinite(cost):
            costs.append((cost, i))
    costs.sort()
    for _, i in costs:
        cx, cy = cands[i]
        for ax, ay, b, _ in live:  # feasible: every live half-plane holds (a loop: cheaper than all() of a generator)
            if not ax * cx + ay * cy - b >= -1e-12:
                break
        else:
            return cx, cy
    return None
