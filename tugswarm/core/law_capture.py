"""``capture``: a decentralised slot-seeking law under which every robot reaches the hull when there is room.

Why the paper's law stalls (docs/capture.md): a robot whose projection ``rbar_i`` is a vertex sits where
``g`` is flat, and the robots attached on the two adjacent edges, closer than ``dmin``, push back through
``c_ij`` as hard as ``d^2`` pulls in; nothing in ``grad phi_i`` points along the hull to the free stretches.
This law keeps the paper's three goals in the paper's order but gives each its own mechanism:

1. **No collisions, spacing kept** (first): a safety filter of half-planes ``a . u_i >= b`` with ``b <= 0``
   in every safe state (so ``u_i = 0`` satisfies them all):

   * each neighbour ``j`` in range: ``n_ij . u_i >= -w alpha (c_ij - c_safe)``, ``n_ij`` the unit vector
     from ``j`` to ``i``, ``c_ij = |r_i - r_j| - 2 rho``, ``c_safe = dmin - spacing_tolerance``; ``w = 1/2``
     (each robot of a free pair takes half), ``1`` when ``j`` is known to be attached (it holds);
   * the hull: ``n_i . u_i >= -(alpha e_i + dock_speed)``, ``e_i = sd_i - rho`` (contact in finite time,
     at ``dock_speed``); the workspace wall: ``-rhat_i . u_i >= -alpha (R - |r_i| - rho)``.

   A distance to a point or to a convex set is convex, so ``|x + w| >= |x| + n . w`` along a whole straight
   step: with ``alpha dt <= 1`` no clearance falls below ``c_safe`` *within* an explicit Euler step
   (docs/capture.md, Prop. 1). The filter projects the nominal velocity on the half-planes (so a blocked
   robot slides along its neighbour), then scales it back, direction kept, until all hold exactly.

2. **Contact** (second): a nominal velocity to a *landing point* on the hull, chosen from the robot's own
   projection and its neighbours' (arc coordinate ``s``, counter-clockwise). A neighbour ``j`` *blocks* the
   boundary points within ``D = (dmin + 2 rho)(1 + landing_margin)`` of its projection when it is attached,
   or free and committed (``e_j < claim height``) and ahead in the order ``(e_j, j) < (e_i, i)`` (acyclic:
   the lowest robot is blocked by attached ones only). Free here: grasp ascent (3.). Blocked: the nearest
   free end of the blocked arc that the robot can *verify* (it is sure to see every robot that could block
   that point); none verified: an approaching robot aims at the nearer end it sees, a robot in the lane
   circulates in its own fixed direction, counter-clockwise if its index is even, clockwise if odd (a
   direction that is the robot's identity, not a choice from what it sees, never chatters; half the fleet
   searches each way, so the nearest gap is found about twice as fast, and a crowd that arrives on one side
   wraps round both sides of the hull instead of one). A robot travels in a *lane* at clearance ``lane`` above the hull (above attached robots)
   and descends in a funnel ``e_ref = lane min(1, |delta| / (funnel lane))`` near its landing point. A free
   robot pressing on a free neighbour ahead of it in the order backs off (right of way: no standoffs).

3. **Grasp quality** (third): on a free stretch the landing point is the nearest local maximum of ``|rbar|``
   in the direction in which it grows (the paper's ``g`` ascent): a vertex, or the end of the free stretch,
   tight against an attached robot. So every landing is at a vertex or ``D`` from an attached robot: robots
   build chains from the vertices, as the central optimum does, and no landing wastes a gap (capacity
   argument, docs/capture.md).

Decentralised: robot ``i`` uses its own position and the positions (and attached flags, when known;
without them attached robots still block, by their clearance) of the robots within ``neighbour_range``;
ties in the order are broken by index, and the index's parity sets the sweep direction (the daemon evaluates
its own tug as row 0, so a daemon-driven tug always sweeps counter-clockwise until tugs carry their number
into the law). Pure: numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tugswarm.core.field_batch import neighbour_pairs
from tugswarm.core.field_params import FieldParams
from tugswarm.core.geometry import Hull
from tugswarm.core.law_capture_arcs import arc_coordinates, blocked_half_widths, sees_blockers
from tugswarm.core.law_capture_one import capture_velocity_of_one
from tugswarm.core.laws import LAWS, grouped_pairs, register_law, saturate

__all__ = ["CaptureLaw", "Plan"]

_BIG = 1e300  # arc offset meaning "no landing point known: keep circulating"


@dataclass(frozen=True, slots=True, eq=False)
class Plan:
    """What :meth:`CaptureLaw.plan` decided: per robot (arrays of length M) and per safety half-plane."""

    s: NDArray[np.float64]
    """Arc coordinate of the robot's projection [m]."""
    clearance: NDArray[np.float64]
    """Hull clearance ``e_i = sd_i - rho`` [m]."""
    free_here: NDArray[np.bool_]
    """The projection is a free landing point (no neighbour seen blocks it)."""
    x_right: NDArray[np.float64]
    """Arc offset (>= 0) of the nearest free point counter-clockwise [m]."""
    x_left: NDArray[np.float64]
    """Arc offset (<= 0) of the nearest free point clockwise [m]."""
    verified_right: NDArray[np.bool_]
    verified_left: NDArray[np.bool_]
    delta: NDArray[np.float64]
    """Arc offset of the landing point [m]; ``+-1e300``: none known, circulate counter-clockwise (+) or clockwise (-)."""
    nominal: NDArray[np.float64]
    """(M, 2) nominal velocity [m/s], before the safety filter (0 for attached robots)."""
    cons_robot: NDArray[np.int64]
    """Robot of each half-plane ``cons_normal . u >= cons_bound``."""
    cons_normal: NDArray[np.float64]
    cons_bound: NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class CaptureLaw:
    """The ``capture`` law (module doc). Distances in metres, rates in 1/s, speeds in m/s."""

    speed_limit_mps: float | None = None
    """Cruise speed cap; None = no own cap (the platform's speed limit saturates it, direction kept)."""
    gain_per_s: float = 3.0
    """Proportional gain of the nominal velocity (speed = gain x distance to the lane target, capped)."""
    alpha_per_s: float = 5.0
    """Rate of the safety half-planes; the in-step guarantee needs ``alpha_per_s * dt <= 1``."""
    dock_speed_mps: float = 0.02
    """Approach speed allowed at contact (finite-time contact), also the nominal's speed floor."""
    spacing_tolerance_m: float | None = None
    """Every pair stays at least ``dmin - spacing_tolerance_m`` apart (clearance); None = 0.2 ``dmin``."""
    landing_margin: float = 0.02
    """Landing spacing ``D`` above ``dmin + 2 rho``, as a fraction of ``dmin`` (absorbs the capture tolerance)."""
    lane_factor: float = 1.25
    """Lane clearance above the hull, in units of ``dmin + 2 rho`` (>= 1: above the attached robots)."""
    claim_fraction: float = 0.5
    """Below this fraction of the lane height a free robot is committed to its landing point and blocks it."""
    funnel: float = 0.5
    """Width of the landing funnel in lane heights (the descent starts this far from the landing point)."""
    approach_height: float = 1.5
    """Blocked and nothing verified: above this clearance (in lane heights) aim at the nearer end seen,
    below it circulate (:attr:`sweep_by_parity`); ``inf``: always circulate."""
    verify_slack: float = 0.25
    """Clearance of a potential blocker assumed when verifying, as a fraction of the claim height."""
    yield_margin: float = 0.25
    """Right of way: within ``c_safe`` + this (in units of ``dmin + 2 rho``) of a free robot ahead in the
    order, a robot moving towards it backs off instead; 0 = never."""
    passes: int = 3
    """Cyclic projection passes of the safety filter's fallback."""
    landing_tolerance: float = 0.25
    """Dead band around the landing point, as a fraction of ``dmin``: within it the robot descends straight
    to the hull (the arc offset counts from the band's edge, so the nominal stays continuous). A boat
    steers by its heading and cannot settle a landing point to the millimetre; without the band it circles
    the point at funnel height instead of docking (seen in the SITL pair test)."""
    sweep_by_parity: bool = True
    """Blind robots in the lane circulate counter-clockwise if their index (within their group) is even,
    clockwise if odd: half the fleet searches each way, and a robot's direction never changes (it is its
    identity, not its state). False: every blind robot goes counter-clockwise."""
    name: str = "capture"

    def __post_init__(self) -> None:
        for key in ("gain_per_s", "alpha_per_s", "dock_speed_mps", "claim_fraction", "funnel", "approach_height"):
            if not getattr(self, key) > 0:
                raise ValueError(f"{key}: must be > 0, got {getattr(self, key)}")
        for key in ("speed_limit_mps", "spacing_tolerance_m"):
            value = getattr(self, key)
            if value is not None and not value > 0:
                raise ValueError(f"{key}: must be > 0 or None, got {value}")
        for key in ("landing_margin", "verify_slack", "yield_margin", "passes", "landing_tolerance"):
            if not getattr(self, key) >= 0:
                raise ValueError(f"{key}: must be >= 0, got {getattr(self, key)}")
        if not self.lane_factor >= 1.0:
            raise ValueError(f"lane_factor: must be >= 1 (the lane passes above attached robots), got {self.lane_factor}")
        if not self.claim_fraction < 1.0:
            raise ValueError(f"claim_fraction: must be < 1, got {self.claim_fraction}")

    def spacing(self, params: FieldParams) -> tuple[float, float, float, float]:
        """``(c_safe, D, lane, claim)`` for these field parameters [m]: kept clearance, landing spacing
        (centre to centre), lane clearance, claim clearance."""
        tol = 0.2 * params.dmin if self.spacing_tolerance_m is None else self.spacing_tolerance_m
        pitch = params.dmin + 2.0 * params.robot_radius
        lane = self.lane_factor * pitch
        return max(params.dmin - tol, 0.0), pitch + self.landing_margin * params.dmin, lane, self.claim_fraction * lane

    def plan(self, positions: NDArray[np.float64], attached: NDArray[np.bool_], hull: Hull, params: FieldParams,
             groups: NDArray[np.int64] | None = None) -> Plan:
        """Every robot's landing decision, nominal velocity and safety half-planes (see :class:`Plan`)."""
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
        with np.errstate(invalid="ignore", divide="ignore"):
            ux = np.where(dist > 0.0, dx / dist, 0.0)
            uy = np.where(dist > 0.0, dy / dist, 0.0)
        # directed pairs (me, other), both ways, for free "me"; (nx, ny) points from other to me
        me, ot = np.concatenate((pi, pj)), np.concatenate((pj, pi))
        nx, ny = np.concatenate((ux, -ux)), np.concatenate((uy, -uy))
        clear = np.concatenate((dist, dist)) - 2.0 * rho
        keep = ~att[me]
        me, ot, nx, ny, clear = me[keep], ot[keep], nx[keep], ny[keep], clear[keep]
        ahead_of_me = (e[ot] < e[me]) | ((e[ot] == e[me]) & (ot < me))

        # ---- blocked arcs seen by each robot, relative to its projection; nearest free points both ways
        blocks = att[ot] | ((e[ot] < claim) & ahead_of_me)
        bm, bo = me[blocks], ot[blocks]
        rel = np.mod(s[bo] - s[bm] + 0.5 * perimeter, perimeter) - 0.5 * perimeter
        lo, hi = rel - behind[bo], rel + ahead[bo]
        x_right, x_left = np.zeros(n), np.zeros(n)
        for _ in range(len(bm) + 1):  # hop over chained arcs; ends after at most (chain length + 1) rounds
            cover = (lo < x_right[bm]) & (x_right[bm] < hi)
            if not cover.any():
                break
            np.maximum.at(x_right, bm[cover], hi[cover])
        for _ in range(len(bm) + 1):
            cover = (lo < x_left[bm]) & (x_left[bm] < hi)
            if not cover.any():
                break
            np.minimum.at(x_left, bm[cover], lo[cover])
        next_right, next_left = np.full(n, np.inf), np.full(n, -np.inf)
        np.minimum.at(next_right, bm[lo >= 0.0], lo[lo >= 0.0])
        np.maximum.at(next_left, bm[hi <= 0.0], hi[hi <= 0.0])
        free_here = (x_right == 0.0) & (x_left == 0.0)

        # ---- 3. grasp ascent on a free stretch: d|rbar|/ds = t . rbar / |rbar|; vertices are the maxima
        t_edge = hull.tangents[edge]
        sigma = np.where(proj.on_edge, np.sign(proj.point[:, 0] * t_edge[:, 0] + proj.point[:, 1] * t_edge[:, 1]), 0.0)
        to_vertex = np.where(sigma > 0, hull.edge_lengths[edge] - offset, offset)
        ascent = sigma * np.minimum(to_vertex, np.where(sigma > 0, next_right, -next_left))

        # ---- 2. blocked: nearest verified free end; else the nearer end seen (approaching) or the robot's own sweep (in the lane)
        height = self.verify_slack * claim
        ok_r = sees_blockers(hull, normal, sd, s, x_right, +1, landing, rho, height, params.neighbour_range)
        ok_l = sees_blockers(hull, normal, sd, s, x_left, -1, landing, rho, height, params.neighbour_range)
        go_r = ok_r & (~ok_l | (x_right <= -x_left))
        nearer = np.where(x_right <= -x_left, x_right, x_left)
        sweep = np.where(_rank_in_group(n, groups) % 2 == 1, -np.inf, np.inf) if self.sweep_by_parity else np.inf
        blind = np.where(e > self.approach_height * lane, nearer, sweep)
        escape = np.where(go_r, x_right, np.where(ok_l, x_left, blind))
        delta = np.nan_to_num(np.where(free_here, ascent, escape), posinf=_BIG, neginf=-_BIG)

        # ---- nominal: to the lane point above the landing point, down the funnel near it
        aim = np.sign(delta) * np.maximum(np.abs(delta) - self.landing_tolerance * params.dmin, 0.0)
        step = np.clip(aim, -lane, lane)
        e_ref = lane * np.minimum(1.0, np.abs(aim) / (self.funnel * lane))
        w = step[:, None] * tangent - (e - e_ref)[:, None] * normal
        wn = np.hypot(w[:, 0], w[:, 1])
        speed = np.maximum(self.gain_per_s * wn, self.dock_speed_mps)
        if self.speed_limit_mps is not None:
            speed = np.minimum(speed, self.speed_limit_mps)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where((wn > 0.0)[:, None], w * (speed / wn)[:, None], 0.0)
        u[att] = 0.0
        if self.yield_margin > 0.0:  # right of way: back off (away and outwards) from a free robot ahead
            margin = self.yield_margin * (params.dmin + 2.0 * rho)
            press = ~att[ot] & ahead_of_me & (clear < c_safe + margin) & (nx * u[me, 0] + ny * u[me, 1] < 0.0)
            if press.any():
                back = normal.copy()
                np.add.at(back, me[press], np.column_stack((nx[press], ny[press])))
                bn = np.hypot(back[:, 0], back[:, 1])
                back = back / np.where(bn > 0.0, bn, 1.0)[:, None]
                yielding = np.zeros(n, dtype=bool)
                yielding[me[press]] = True
                u = np.where(yielding[:, None], back * (self.gain_per_s * margin), u)

        # ---- 1. the safety half-planes a . u >= b
        pair_b = -self.alpha_per_s * np.where(att[ot], 1.0, 0.5) * (clear - c_safe)
        rn = np.hypot(p[:, 0], p[:, 1])
        inward = -p / np.where(rn > 0.0, rn, 1.0)[:, None]
        free = np.flatnonzero(~att)
        return Plan(
            s=s, clearance=e, free_here=free_here, x_right=x_right, x_left=x_left, verified_right=ok_r,
            verified_left=ok_l, delta=delta, nominal=u,
            cons_robot=np.concatenate((me, free, free)),
            cons_normal=np.concatenate((np.column_stack((nx, ny)), normal[free], inward[free])),
            cons_bound=np.concatenate((
                pair_b,
                -(self.alpha_per_s * np.maximum(e[free], 0.0) + self.dock_speed_mps),
                -self.alpha_per_s * np.maximum(params.workspace_radius - rn[free] - rho, 0.0),
            )),
        )

    def velocities(self, positions: NDArray[np.float64], attached: NDArray[np.bool_], hull: Hull,
                   params: FieldParams, groups: NDArray[np.int64] | None = None) -> NDArray[np.float64]:
        """(M, 2) velocities [m/s]: :meth:`plan`'s nominal through the safety filter; attached robots get 0."""
        p = np.asarray(positions, dtype=float).reshape(-1, 2)
        if len(p) == 0:
            return np.zeros((0, 2))
        att = np.asarray(attached, dtype=bool).reshape(-1)
        plan = self.plan(p, att, hull, params, groups)
        u = safety_filter(plan.nominal, plan.cons_robot, plan.cons_normal, plan.cons_bound, self.passes)
        if self.speed_limit_mps is not None:
            u = saturate(u, self.speed_limit_mps)
        u[att] = 0.0
        return u

    def velocity_of_one(self, own: NDArray[np.float64], neighbours: NDArray[np.float64],
                        neighbours_attached: NDArray[np.bool_], hull: Hull, params: FieldParams,
                        field: tuple[float, NDArray[np.float64]] | None = None) -> NDArray[np.float64]:
        """:class:`~tugswarm.core.laws.OneRobotLaw`: row 0 of :meth:`velocities` (own robot first, never
        attached) on Python floats (``law_capture_one.py``: ~0.1 ms, not milliseconds); ``field`` is unused."""
        return np.array(capture_velocity_of_one(self, own, neighbours, neighbours_attached, hull, params))


def _rank_in_group(n: int, groups: NDArray[np.int64] | None) -> NDArray[np.int64]:
    """Each row's index among the rows of its group, in row order (its robot number within its trial)."""
    if groups is None:
        return np.arange(n)
    g = np.asarray(groups, dtype=np.int64)
    order = np.argsort(g, kind="stable")
    sorted_g = g[order]
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n) - np.searchsorted(sorted_g, sorted_g, side="left")
    return rank


def safety_filter(u: NDArray[np.float64], robot: NDArray[np.int64], a: NDArray[np.float64], b: NDArray[np.float64],
                  passes: int) -> NDArray[np.float64]:
    """The velocities nearest to ``u`` (M, 2) that satisfy every half-plane ``a_k . u_robot_k >= b_k``.

    A robot whose nominal violates a half-plane gets the exact solution of its 2-D quadratic programme: the
    optimum lies on one constraint line or at the crossing of two, one of them violated by the nominal
    (all such candidates are enumerated; cyclic projection is the fallback). Then an exact scale-back: the largest ``lambda`` in [0, 1]
    with ``lambda u`` feasible, which exists when every ``b_k <= 0``, i.e. in every safe state (a robot
    already inside a margin gets the best effort, which moves it out).
    """
    n = len(u)
    if len(robot) == 0:
        return u
    order = np.argsort(robot, kind="stable")
    robot, a, b = robot[order], a[order], b[order]
    slot = np.arange(len(robot)) - np.searchsorted(robot, np.arange(n))[robot]
    width = int(slot.max()) + 1
    ax, ay, bb = np.zeros((n, width)), np.zeros((n, width)), np.full((n, width), -_BIG)
    ax[robot, slot], ay[robot, slot], bb[robot, slot] = a[:, 0], a[:, 1], b
    u0 = u
    u = u.copy()
    hard = np.flatnonzero((ax * u[:, 0:1] + ay * u[:, 1:2] < bb).any(axis=1))
    if len(hard):
        h_ax, h_ay, h_bb = ax[hard], ay[hard], bb[hard]
        guess = u[hard]
        for _ in range(passes):  # cyclic projection: the fallback if enumeration finds nothing (rounding)
            for m in range(width):
                fix = np.maximum(h_bb[:, m] - (h_ax[:, m] * guess[:, 0] + h_ay[:, m] * guess[:, 1]), 0.0)
                guess = guess + fix[:, None] * np.column_stack((h_ax[:, m], h_ay[:, m]))
        u[hard] = _exact_qp(u0[hard], h_ax, h_ay, h_bb, guess)
    dot = ax * u[:, 0:1] + ay * u[:, 1:2]
    short = dot < bb - 1e-12  # rounding of an exact solution on a line through the origin is not a violation
    ratio = np.where(short, bb / np.where(short, dot, -1.0), 1.0)
    return u * np.clip(ratio.min(axis=1), 0.0, 1.0)[:, None]


def _exact_qp(u0: NDArray[np.float64], ax: NDArray[np.float64], ay: NDArray[np.float64], bb: NDArray[np.float64],
              fallback: NDArray[np.float64]) -> NDArray[np.float64]:
    """``argmin |u - u0|^2`` s.t. ``ax u_x + ay u_y >= bb`` (rows: robots, columns: constraints), by enumeration."""
    # 0 is feasible, so the optimum lies within |u0| of u0: half-planes whose line misses that disc never
    # bind and are dropped, which leaves a handful per robot
    gap = bb - (ax * u0[:, 0:1] + ay * u0[:, 1:2])
    relevant = -gap <= np.hypot(u0[:, 0], u0[:, 1])[:, None] + 1e-12
    count = relevant.sum(axis=1)
    if len(u0) > 1 and count.max() > 4 and (count <= 4).any():  # a few crowded robots: solve them apart
        out = np.empty_like(u0)
        for part in (count <= 4, count > 4):
            out[part] = _exact_qp(u0[part], ax[part], ay[part], bb[part], fallback[part])
        return out
    keep = max(int(count.max()), 1)
    cols = np.argsort(~relevant, axis=1, kind="stable")[:, :keep]
    rows = np.arange(len(u0))[:, None]
    live = relevant[rows, cols]
    ax, ay = np.where(live, ax[rows, cols], 0.0), np.where(live, ay[rows, cols], 0.0)
    bb, gap = np.where(live, bb[rows, cols], -_BIG), np.where(live, gap[rows, cols], -_BIG)
    h, w = ax.shape
    cands = [u0[:, None, :], u0[:, None, :] + (np.maximum(gap, 0.0))[..., None] * np.stack((ax, ay), axis=-1)]
    ii, jj = np.triu_indices(w, k=1)
    if len(ii):
        a1x, a1y, b1 = ax[:, ii], ay[:, ii], bb[:, ii]
        a2x, a2y, b2 = ax[:, jj], ay[:, jj], bb[:, jj]
        det = a1x * a2y - a1y * a2x
        ok = np.abs(det) > 1e-12
        sdet = np.where(ok, det, 1.0)
        cx = np.where(ok, (b1 * a2y - b2 * a1y) / sdet, np.nan)
        cy = np.where(ok, (a1x * b2 - a2x * b1) / sdet, np.nan)
        cands.append(np.stack((cx, cy), axis=-1))
    c = np.concatenate(cands, axis=1)  # (h, C, 2)
    slack = ax[:, None, :] * c[..., 0:1] + ay[:, None, :] * c[..., 1:2] - bb[:, None, :]  # (h, C, w)
    feasible = np.all(slack >= -1e-12, axis=2) & np.all(np.isfinite(c), axis=2)
    cost = np.where(feasible, ((c - u0[:, None, :]) ** 2).sum(axis=2), np.inf)
    best = np.argmin(cost, axis=1)
    rows = np.arange(h)
    return np.where(np.isfinite(cost[rows, best])[:, None], c[rows, best], fallback)


if "capture" not in LAWS:  # registered on import; laws.py imports this module at its end
    register_law("capture", CaptureLaw)
