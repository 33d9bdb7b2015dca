"""``capture``: a decentralised slot-seeking law under which every robot reaches the hull when there is room.

Why the paper's law stalls (docs/capture.md): a robot whose projection ``rbar_i`` is a vertex sits where
``g`` is flat, and the robots already attached on the two adjacent edges, closer than ``dmin``, push back
through ``c_ij`` exactly as hard as ``d^2`` pulls in; nothing in ``grad phi_i`` points along the hull
towards the free stretches. This law keeps the paper's three goals in the paper's order but gives each its
own mechanism instead of one weighted sum:

1. **No collisions, spacing kept** (first): a safety filter. Every constraint is a half-plane
   ``a . u_i >= b`` with ``b <= 0`` (so ``u_i = 0`` always satisfies all of them):

   * each neighbour ``j`` within ``ds``: ``n_ij . u_i >= -w alpha (c_ij - c_safe)`` with ``n_ij`` the
     unit vector from ``j`` to ``i``, ``c_ij = |r_i - r_j| - 2 rho`` and ``c_safe = dmin - tol``
     (``tol`` = ``spacing_tolerance_m``); ``w = 1/2`` (each robot of a free pair takes half), ``1``
     when ``j`` is known to be attached (it holds still);
   * the hull: ``n_i . u_i >= -(alpha e_i + dock_speed)`` with ``e_i = sd_i - rho`` (contact at
     ``dock_speed``, in finite time, never faster);
   * the workspace wall: ``-rhat_i . u_i >= -alpha (R - |r_i| - rho)``.

   Distances to a point and to a convex set are convex, so ``|x + w| >= |x| + n . w`` along the whole
   straight step: with ``alpha dt <= 1`` every clearance stays above ``c_safe`` *within* every explicit
   Euler step, not only at its ends (docs/capture.md, Prop. 1). The filter projects the nominal velocity
   on the half-planes a few times (so a blocked robot slides along its neighbour instead of stopping)
   and then scales it back, direction kept, until every constraint holds exactly.

2. **Contact** (second): a nominal velocity towards a *landing point* on the hull, chosen from the
   robot's own projection and the projections of the neighbours it sees (arc coordinate ``s`` along the
   perimeter, counter-clockwise). A neighbour ``j`` *blocks* the boundary points within ``D = dmin +
   2 rho + landing_margin`` (Euclidean) of its projection when it is attached or committed to landing
   (``e_j < claim_height``) and lower in the order ``(e_j, j) < (e_i, i)`` (so blocking is acyclic: the
   lowest robot is blocked only by attached ones). If ``rbar_i`` is not blocked the landing point is
   reached by grasp ascent (3.); if it is, the robot moves to the nearest free end of the blocked arc it
   can verify (every robot that could block that point is within its sensing range), or, when it can
   verify none, counter-clockwise (one convention for everyone, so blocked robots never meet head on
   because of their choices). Away from its landing point a robot travels in a *lane* at clearance
   ``lane_height`` above the hull (above the attached robots), and descends in a funnel
   ``e_ref = lane_height min(1, |ds| / lane_height)`` as it nears it.

3. **Grasp quality** (third): on a free stretch, the landing point is the nearest local maximum of
   ``|rbar|`` in the direction in which ``|rbar|`` grows (the paper's ``g`` ascent): a vertex, or the end
   of the free stretch, i.e. tight against an attached robot. Every landing is therefore at a vertex or
   at exactly ``D`` from an attached robot: no landing leaves a gap that is wasted (docs/capture.md:
   the capacity argument), and the robots build chains from the vertices, as the central optimum does.

Decentralised: robot ``i`` uses its own position and the positions (and, if known, the attached flags)
of the robots within ``neighbour_range``; ties in the order are broken by batch index. Pure: numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tugswarm.core.field_batch import neighbour_pairs
from tugswarm.core.field_params import FieldParams
from tugswarm.core.geometry import Hull
from tugswarm.core.laws import LAWS, grouped_pairs, register_law, saturate

__all__ = ["CaptureLaw", "Plan", "arc_coordinates", "blocked_half_widths", "boundary_at"]

_BIG = 1e300


def _edge_starts(hull: Hull) -> NDArray[np.float64]:
    return np.concatenate(([0.0], np.cumsum(hull.edge_lengths)[:-1]))


def arc_coordinates(hull: Hull, proj_point: NDArray[np.float64], on_edge: NDArray[np.bool_],
                    index: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """Arc coordinate ``s`` (from vertex 0, counter-clockwise), edge ``k`` and offset along it of boundary points.

    A vertex projection is reported on the edge that starts at it (offset 0).
    """
    k = np.asarray(index, dtype=np.int64)
    v = hull.vertices[k]
    t = hull.tangents[k]
    offset = np.where(on_edge, (proj_point[:, 0] - v[:, 0]) * t[:, 0] + (proj_point[:, 1] - v[:, 1]) * t[:, 1], 0.0)
    offset = np.clip(offset, 0.0, hull.edge_lengths[k])
    return _edge_starts(hull)[k] + offset, k, offset


def boundary_at(hull: Hull, s: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """Boundary point, edge and offset at arc coordinates ``s`` (wrapped modulo the perimeter)."""
    starts = _edge_starts(hull)
    s = np.mod(np.asarray(s, dtype=float), hull.perimeter)
    k = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(starts) - 1)
    offset = np.minimum(s - starts[k], hull.edge_lengths[k])
    return hull.vertices[k] + offset[:, None] * hull.tangents[k], k, offset


def blocked_half_widths(hull: Hull, edge: NDArray[np.int64], offset: NDArray[np.float64],
                        point: NDArray[np.float64], radius: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Arc lengths ``(ahead, behind)`` from boundary points to the first boundary point at Euclidean ``radius``.

    Counter-clockwise (``ahead``) and clockwise (``behind``): the boundary points closer than ``radius`` to
    ``point`` form the arc ``(s - behind, s + ahead)``. Walks edge by edge (distance to a point of a convex
    curve grows along it up to the far side; the radius is small against the hull).
    """
    n = len(point)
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
            # the next edge, walked from its end nearest to the point: a + tau * d, tau >= 0
            a = hull.vertices[k] if direction > 0 else hull.vertices[(k + 1) % kk]
            d = hull.tangents[k] * direction
            wx, wy = a[:, 0] - point[:, 0], a[:, 1] - point[:, 1]
            wd = wx * d[:, 0] + wy * d[:, 1]
            disc = wd * wd - (wx * wx + wy * wy) + radius * radius
            tau = -wd + np.sqrt(np.maximum(disc, 0.0))
            hit = todo & (disc >= 0.0) & (tau <= lengths[k])
            width = np.where(hit, rem + np.maximum(tau, 0.0), width)
            rem = np.where(todo & ~hit, rem + lengths[k], rem)
        out.append(np.where(np.isnan(width), rem, width) if n else width)
    return out[0], out[1]


@dataclass(frozen=True, slots=True, eq=False)
class Plan:
    """What :meth:`CaptureLaw.plan` decided, per robot (arrays of length M) and per safety constraint."""

    s: NDArray[np.float64]
    """Arc coordinate of the robot's projection (counter-clockwise from vertex 0) [m]."""
    clearance: NDArray[np.float64]
    """Hull clearance ``e_i = sd_i - rho`` [m]."""
    free_here: NDArray[np.bool_]
    """The projection is a free landing point (not blocked by a neighbour it sees)."""
    x_right: NDArray[np.float64]
    """Arc offset of the nearest free point counter-clockwise (0 when free here) [m]."""
    x_left: NDArray[np.float64]
    """Arc offset (<= 0) of the nearest free point clockwise [m]."""
    verified_right: NDArray[np.bool_]
    verified_left: NDArray[np.bool_]
    delta: NDArray[np.float64]
    """Arc offset of the landing point (``+-1e300``: circulate, no landing point known) [m]."""
    nominal: NDArray[np.float64]
    """(M, 2) nominal velocity [m/s] (0 for attached robots)."""
    cons_robot: NDArray[np.int64]
    """Robot of each half-plane ``cons_normal . u >= cons_bound``."""
    cons_normal: NDArray[np.float64]
    cons_bound: NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class CaptureLaw:
    """The ``capture`` law (module doc). Distances in metres, rates in 1/s, speeds in m/s."""

    speed_limit_mps: float | None = None
    """Cruise speed cap; None = no own cap (the platform's speed limit saturates, direction kept)."""
    gain_per_s: float = 3.0
    """Proportional gain of the nominal velocity (speed = gain x distance to the lane target, capped)."""
    alpha_per_s: float = 5.0
    """Rate of the safety constraints; the exact in-step guarantee needs ``alpha_per_s * dt <= 1``."""
    dock_speed_mps: float = 0.02
    """Approach speed allowed at contact (finite-time contact; also the nominal's speed floor)."""
    spacing_tolerance_m: float | None = None
    """Clearance kept: every pair stays >= ``dmin - spacing_tolerance_m`` apart; None = 0.2 ``dmin``."""
    landing_margin: float = 0.0
    """Extra landing spacing as a fraction of ``dmin`` (attached robots end >= (1 + this) dmin apart)."""
    lane_factor: float = 1.25
    """Lane clearance above the hull, in units of ``dmin + 2 rho``."""
    claim_fraction: float = 0.5
    """A free robot below this fraction of the lane height is committed to its landing point and blocks it."""
    passes: int = 3
    """Projection passes of the safety filter before the exact scale-back."""
    ccw_when_unverified: bool = True
    """Blocked and no free end verified: go counter-clockwise (True) or to the nearer end seen (False)."""
    verify_slack: float = 0.25
    """Clearance of a potential blocker assumed when verifying a free point, as a fraction of the claim height."""
    ascent_height: float | None = None
    """Grasp ascent only below this clearance (in lane heights); None = everywhere (far robots aim at vertices)."""
    name: str = "capture"

    def __post_init__(self) -> None:
        for key in ("gain_per_s", "alpha_per_s", "dock_speed_mps", "lane_factor", "claim_fraction"):
            if not getattr(self, key) > 0:
                raise ValueError(f"{key}: must be > 0, got {getattr(self, key)}")
        if self.speed_limit_mps is not None and not self.speed_limit_mps > 0:
            raise ValueError(f"speed_limit_mps: must be > 0 or None, got {self.speed_limit_mps}")
        if self.spacing_tolerance_m is not None and not self.spacing_tolerance_m > 0:
            raise ValueError(f"spacing_tolerance_m: must be > 0 or None, got {self.spacing_tolerance_m}")
        if not self.landing_margin >= 0:
            raise ValueError(f"landing_margin: must be >= 0, got {self.landing_margin}")
        if not self.lane_factor >= 1.0:
            raise ValueError(f"lane_factor: must be >= 1 (the lane passes above attached robots), got {self.lane_factor}")
        if not self.claim_fraction < 1.0:
            raise ValueError(f"claim_fraction: must be < 1, got {self.claim_fraction}")
        if self.passes < 0:
            raise ValueError(f"passes: must be >= 0, got {self.passes}")

    # ------------------------------------------------------------------ geometry of the rule
    def spacing(self, params: FieldParams) -> tuple[float, float, float, float]:
        """``(c_safe, D, lane_height, claim_height)`` for these field parameters [m]."""
        tol = 0.2 * params.dmin if self.spacing_tolerance_m is None else self.spacing_tolerance_m
        c_safe = max(params.dmin - tol, 0.0)
        pitch = params.dmin + 2.0 * params.robot_radius
        landing = pitch + self.landing_margin * params.dmin
        lane = self.lane_factor * pitch
        return c_safe, landing, lane, self.claim_fraction * lane

    def plan(
        self,
        positions: NDArray[np.float64],
        attached: NDArray[np.bool_],
        hull: Hull,
        params: FieldParams,
        groups: NDArray[np.int64] | None = None,
    ) -> Plan:
        """Every robot's landing decision and nominal velocity (before the safety filter); see :class:`Plan`."""
        p = np.asarray(positions, dtype=float).reshape(-1, 2)
        att = np.asarray(attached, dtype=bool).reshape(-1)
        n = len(p)
        rho = params.robot_radius
        c_safe, landing, lane, claim = self.spacing(params)
        perimeter = hull.perimeter

        proj = hull.closest_boundary_points(p)
        sd = proj.signed_distance
        e = sd - rho
        s, edge, offset = arc_coordinates(hull, proj.point, proj.on_edge, proj.index)
        normal = proj.normal
        tangent = np.column_stack((-normal[:, 1], normal[:, 0]))
        ahead, behind = blocked_half_widths(hull, edge, offset, proj.point, landing)

        if groups is None:
            pi, pj, dx, dy, dist = neighbour_pairs(p, params)
        else:
            pi, pj, dx, dy, dist = grouped_pairs(p, np.asarray(groups, dtype=np.int64), params)
        # directed pairs: (me, other) both ways; unit vector from other to me
        with np.errstate(invalid="ignore", divide="ignore"):
            ux = np.where(dist > 0.0, dx / dist, 0.0)
            uy = np.where(dist > 0.0, dy / dist, 0.0)
        me = np.concatenate((pi, pj))
        ot = np.concatenate((pj, pi))
        nx = np.concatenate((ux, -ux))
        ny = np.concatenate((uy, -uy))
        clear = np.concatenate((dist, dist)) - 2.0 * rho
        keep = ~att[me]
        me, ot, nx, ny, clear = me[keep], ot[keep], nx[keep], ny[keep], clear[keep]

        # ---- 2./3. landing point in arc coordinates relative to my projection
        order_lower = (e[ot] < e[me]) | ((e[ot] == e[me]) & (ot < me))
        blocks = att[ot] | ((e[ot] < claim) & order_lower)
        bm, bo = me[blocks], ot[blocks]
        rel = np.mod(s[bo] - s[bm] + 0.5 * perimeter, perimeter) - 0.5 * perimeter
        lo, hi = rel - behind[bo], rel + ahead[bo]
        x_right = np.zeros(n)
        x_left = np.zeros(n)
        for _ in range(len(bm) + 1):  # fixed point: hop over chained blocked arcs (terminates in <= chain+1)
            cover = (lo < x_right[bm]) & (x_right[bm] < hi)
            if not cover.any():
                break
            np.maximum.at(x_right, bm[cover], hi[cover])
        for _ in range(len(bm) + 1):
            cover = (lo < x_left[bm]) & (x_left[bm] < hi)
            if not cover.any():
                break
            np.minimum.at(x_left, bm[cover], lo[cover])
        next_right = np.full(n, np.inf)
        next_left = np.full(n, -np.inf)
        ahead_arc = lo >= 0.0
        np.minimum.at(next_right, bm[ahead_arc], lo[ahead_arc])
        behind_arc = hi <= 0.0
        np.maximum.at(next_left, bm[behind_arc], hi[behind_arc])

        free_here = (x_right == 0.0) & (x_left == 0.0)
        # grasp ascent: d|rbar|/ds = t . rbar / |rbar| on an edge; vertices are the local maxima
        t_edge = hull.tangents[edge]
        climb = proj.point[:, 0] * t_edge[:, 0] + proj.point[:, 1] * t_edge[:, 1]
        sigma = np.where(proj.on_edge, np.sign(climb), 0.0)
        to_vertex = np.where(sigma > 0, hull.edge_lengths[edge] - offset, offset)
        to_block = np.where(sigma > 0, next_right, -next_left)
        ascent = sigma * np.minimum(to_vertex, to_block)
        if self.ascent_height is not None:  # far away: straight in; the ascent starts near the lane
            ascent = np.where(e > self.ascent_height * lane, 0.0, ascent)
        # blocked: nearest free end I can verify (every robot that could block it is within my range; see
        # _sees), else counter-clockwise.
        height = self.verify_slack * claim
        reach = params.neighbour_range
        ok_r = self._sees(hull, p, normal, sd, x_right, s, +1, landing, rho, height, reach)
        ok_l = self._sees(hull, p, normal, sd, x_left, s, -1, landing, rho, height, reach)
        go_r = ok_r & (~ok_l | (x_right <= -x_left))
        unseen = np.inf if self.ccw_when_unverified else np.where(x_right <= -x_left, x_right, x_left)
        escape = np.where(go_r, x_right, np.where(ok_l, x_left, unseen))
        delta = np.where(free_here, ascent, escape)
        delta = np.nan_to_num(delta, posinf=_BIG, neginf=-_BIG)

        # nominal: towards the lane target, descending in a funnel near the landing point
        step = np.clip(delta, -lane, lane)
        e_ref = lane * np.minimum(1.0, np.abs(delta) / lane)
        w = step[:, None] * tangent - (e - e_ref)[:, None] * normal
        wn = np.hypot(w[:, 0], w[:, 1])
        speed = np.maximum(self.gain_per_s * wn, self.dock_speed_mps)
        if self.speed_limit_mps is not None:
            speed = np.minimum(speed, self.speed_limit_mps)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where((wn > 0.0)[:, None], w * (speed / wn)[:, None], 0.0)
        u[att] = 0.0

        # ---- 1. the safety filter's half-planes a . u >= b (b <= 0 in every safe state)
        weight = np.where(att[ot], 1.0, 0.5)
        pb = -self.alpha_per_s * weight * (clear - c_safe)
        rn = np.hypot(p[:, 0], p[:, 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            inward = np.where((rn > 0.0)[:, None], -p / rn[:, None], 0.0)
        free = np.flatnonzero(~att)
        return Plan(
            s=s, clearance=e, free_here=free_here, x_right=x_right, x_left=x_left, verified_right=ok_r,
            verified_left=ok_l, delta=delta, nominal=u,
            cons_robot=np.concatenate((me, free, free)),
            cons_normal=np.concatenate((np.column_stack((nx, ny)), normal[free], inward[free])),
            cons_bound=np.concatenate((
                pb,
                -(self.alpha_per_s * np.maximum(e[free], 0.0) + self.dock_speed_mps),
                -self.alpha_per_s * np.maximum(params.workspace_radius - rn[free] - rho, 0.0),
            )),
        )

    def velocities(
        self,
        positions: NDArray[np.float64],
        attached: NDArray[np.bool_],
        hull: Hull,
        params: FieldParams,
        groups: NDArray[np.int64] | None = None,
    ) -> NDArray[np.float64]:
        """(M, 2) velocities [m/s]: the nominal of :meth:`plan` through the safety filter; attached robots get 0."""
        p = np.asarray(positions, dtype=float).reshape(-1, 2)
        if len(p) == 0:
            return np.zeros((0, 2))
        att = np.asarray(attached, dtype=bool).reshape(-1)
        plan = self.plan(p, att, hull, params, groups)
        u = self._filter(plan.nominal, plan.cons_robot, plan.cons_normal, plan.cons_bound, len(p))
        if self.speed_limit_mps is not None:
            u = saturate(u, self.speed_limit_mps)
        u[att] = 0.0
        return u

    @staticmethod
    def _sees(hull: Hull, p: NDArray[np.float64], normal: NDArray[np.float64], sd: NDArray[np.float64],
              x: NDArray[np.float64], s: NDArray[np.float64], direction: int, landing: float, rho: float,
              height: float, reach: float) -> NDArray[np.bool_]:
        """True where every potential blocker of the boundary point at arc offset ``x`` is within ``reach``.

        A blocker's projection lies within the blocked arc around that point, so at most ``X = |x| +
        extent`` of arc away, and its centre ``rho .. rho + height`` above the hull. Unrolling the offset
        curve through the robot (length ``X + sd Theta``, ``Theta`` the turning of the normal on the way)
        gives ``d <= sqrt((X + sd Theta)^2 + (sd - h)^2)``, which only shrinks as the robot travels along
        its lane towards the point: once verified, a point stays verified (docs/capture.md).
        """
        point, edge, offset = boundary_at(hull, s + x)
        ahead, behind = blocked_half_widths(hull, edge, offset, point, landing)
        extent = ahead if direction > 0 else behind
        _, k_far, off_far = boundary_at(hull, s + x + direction * extent)
        kk = len(hull.vertices)
        if direction < 0:  # walking clockwise onto a vertex, the far side is the previous edge
            k_far = np.where(off_far <= 0.0, (k_far - 1) % kk, k_far)
        n_far = hull.normals[k_far]
        turn = np.arctan2(normal[:, 0] * n_far[:, 1] - normal[:, 1] * n_far[:, 0],
                          normal[:, 0] * n_far[:, 0] + normal[:, 1] * n_far[:, 1])
        theta = np.mod(direction * turn, 2.0 * np.pi)
        along = np.abs(x) + extent + np.maximum(sd, 0.0) * theta
        drop = np.maximum(np.abs(sd - rho), np.abs(sd - rho - height))
        return along * along + drop * drop <= reach * reach

    def _filter(self, u: NDArray[np.float64], ci: NDArray[np.int64], ca: NDArray[np.float64],
                cb: NDArray[np.float64], n: int) -> NDArray[np.float64]:
        """Project ``u`` on the half-planes ``ca . u >= cb`` of robot ``ci`` (``passes`` sweeps), then scale back."""
        if len(ci) == 0:
            return u
        order = np.argsort(ci, kind="stable")
        ci, ca, cb = ci[order], ca[order], cb[order]
        first = np.searchsorted(ci, np.arange(n))
        slot = np.arange(len(ci)) - first[ci]
        width = int(slot.max()) + 1
        ax = np.zeros((n, width))
        ay = np.zeros((n, width))
        bb = np.full((n, width), -_BIG)
        ax[ci, slot], ay[ci, slot], bb[ci, slot] = ca[:, 0], ca[:, 1], cb
        u = u.copy()
        for _ in range(self.passes):
            for m in range(width):
                gap = bb[:, m] - (ax[:, m] * u[:, 0] + ay[:, m] * u[:, 1])
                fix = np.maximum(gap, 0.0)
                u[:, 0] += fix * ax[:, m]
                u[:, 1] += fix * ay[:, m]
        dot = ax * u[:, 0:1] + ay * u[:, 1:2]
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(dot < bb, bb / np.where(dot < bb, dot, -1.0), 1.0)
        scale = np.clip(ratio.min(axis=1), 0.0, 1.0)
        return u * scale[:, None]


if "capture" not in LAWS:  # registered on import (laws.py imports this module at its end)
    register_law("capture", CaptureLaw)
