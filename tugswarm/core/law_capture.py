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
   argument, docs/capture.md). Two refinements keep that structure: a verified free vertex of the landing
   stretch replaces a much poorer chain end (:attr:`CaptureLaw.vertex_gain`), and a disc landing at a vertex
   turns round it to the contact farthest from the origin (:attr:`CaptureLaw.corner_steer`).

**Relay** (:attr:`CaptureLaw.relay`, ``law_capture_relay.py``): attached robots announce the nearest free
landing points beside them that they verify; a blocked robot that verifies no free end of its own takes an
announced point of a neighbour in range that its own view does not show taken, instead of searching blind:
the one of highest ``|rbar|`` when it beats the nearest one by 10 % (:attr:`CaptureLaw.relay_pick`), and keeps
it from step to step (:attr:`CaptureLaw.relay_keep`). Announcements are heard late (a past step's in the
study, a neighbour's last tug state in the daemon). All on by default since session 7. Since session 8 an
attached robot that verifies no point on a side passes on a *gap hint* from the attached neighbour beyond it
(:attr:`CaptureLaw.gap_hints`), and a blind robot in the lane sweeps towards the nearer hint it hears, else
the way its last relayed point or hint lay (:attr:`CaptureLaw.sweep_memory`), else by its parity. Since
session 9 a blind robot keeps the way it sweeps for up to :attr:`CaptureLaw.hint_hold_s` while it hears no
point or hint on that side and only hints on the other (a chain's hint blinks while its gap is filled).

Decentralised: robot ``i`` uses its own position and the positions (and attached flags, when known;
without them attached robots still block, by their clearance) of the robots within ``neighbour_range``,
and what those robots announced (their own verified points, and gap hints they pass on from their own
neighbours: information travels neighbour to neighbour, never through a central node, and a hint only
picks a sweep side, never a landing point);
ties in the order are broken by index, and the robot number's parity sets the sweep direction. A robot's
number is its row within its group, except that :attr:`CaptureLaw.own_index` numbers row 0: the daemon
evaluates its own tug as row 0 and builds its law with ``own_index`` = the tug's index in the fleet config's
``[[tugs]]`` (:meth:`CaptureLaw.for_robot`), so real tugs sweep both ways, as in the study. Pure: numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tugswarm.core.field_batch import neighbour_pairs
from tugswarm.core.field_params import FieldParams
from tugswarm.core.geometry import Hull
from tugswarm.core.law_capture_arcs import boundary_at, edge_starts, hop_over_arcs, hull_view, sees_blockers
from tugswarm.core.law_capture_one import capture_announcement_of_one, capture_steer_of_one, capture_velocity_of_one
from tugswarm.core.law_capture_relay import (END_SLACK_M, VALUE_TIE, Announcements, KeptPoints, announce, hint_distances,
                                             hint_sides, kept_offsets, point_values, relayed_offsets)
from tugswarm.core.laws import LAWS, grouped_pairs, register_law, saturate

__all__ = ["Announcements", "CaptureLaw", "KeptPoints", "Plan"]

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
    relayed: NDArray[np.bool_]
    """The landing point is a neighbour's announced free point (:attr:`CaptureLaw.relay`)."""
    kept: KeptPoints | None
    """With :attr:`CaptureLaw.relay_keep`, the relayed points to keep for the next step; None without."""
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
    funnel: float = 2.0
    """Width of the landing funnel in lane heights (the descent starts this far from the landing point).
    2.0 since session 7 (0.5 before): the robot comes down diagonally instead of along the lane and then down
    (docs/capture.md §5.4-5.5)."""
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
    vertex_gain: float | None = 0.3
    """Land at a verified free vertex of the landing stretch instead of its nearest end when the vertex's
    ``|rbar|`` is higher by more than this fraction (:meth:`_better_vertex`); None = the nearest end always."""
    corner_steer: bool = True
    """Disc robots landing at a vertex turn round it to the contact farthest from the origin
    (:meth:`_corner_turn`); False: they stop where they enter the vertex's normal cone."""
    own_index: int | None = None
    """The robot number of row 0 (its sweep parity): a daemon's own tug, evaluated as row 0 of its batch,
    passes its index in the fleet config (:meth:`for_robot`). None: row 0 is robot 0 of its group, like every
    other row numbered by its place in its group (the study's trials)."""
    relay: bool = True
    """One-hop relay (``law_capture_relay.py``, docs/capture.md §2 L): attached robots announce the nearest
    free landing points beside them that they verify, and a blocked robot that verifies no free end of its
    own takes an announced point not blocked in its view (:attr:`relay_pick`) instead of searching blind.
    The announcements come from a past step (:meth:`announce`; the daemon: the neighbours' tug states). On
    by default since session 7, with :attr:`relay_keep` and :attr:`relay_pick` ``"value"`` (1000 trials per
    scenario, docs/capture-study.md; alone it lost 2 of 1000 ship trials to a robot alternating between
    announcers). False: no announcements are made or heard (the law of 970821e, with the session 7 fixes)."""
    relay_hop: bool = True
    """An announced point that the listener's own view shows taken (the announcement is a state period old):
    True: hop from it, in the direction it was announced, over the blocked arcs the listener sees to the
    next point free in its view, and take that; False: drop it (with nothing else heard, the blind choice).
    (60 trials, announcements 0.1-0.15 s old: crowded 2.27 -> 2.06 times the bound, fleet10 2.10 either way.)"""
    relay_own_side: bool = False
    """With the relay, a robot in the lane takes only announced points in its own sweep direction (above the
    lane, either way). It ends the alternation that left 2 of 1000 ship trials ungrasped (a robot heard a
    point on one side, then an announcer on the other at the edge of its range, every other step) but
    gives back most of the relay's gain (60 trials: crowded 2.06 -> 2.73, fleet10 2.10 -> 2.52)."""
    relay_keep: bool = True
    """With the relay, a robot keeps the relayed point it steers by (``kept``, fed back every step: the
    study's ``simulate``, the daemon's ``TugCore``) and takes it again, moved on past the blocked arcs it
    sees if it has been taken, while it is nearer than every point heard now (with :attr:`relay_pick`
    ``"value"``: worth at least as much) and was last heard less than :attr:`relay_keep_s` ago. Without it a
    robot at the edge of an announcer's range can turn between two announced points every other step and
    never land (2 of 1000 ship trials, docs/capture.md §5.2)."""
    relay_keep_s: float = 1.25
    """How long [s] a kept point that is no longer heard is still steered by (:attr:`relay_keep`). 1.25 since
    session 7 (1.0 before): with the value pick, 3 of 1000 ship trials left a robot circling in the bow's
    vertex cone, where a point heard at one end of the cone expired before the robot crossed it."""
    relay_pick: str = "value"
    """Which heard point a robot with no verified end of its own takes (:attr:`relay`): ``"nearest"``, or
    ``"value"``: the one of highest ``|rbar|`` (of equal ones the nearest) when that beats the nearest one's
    by more than :attr:`relay_pick_gain`, else the nearest; with :attr:`relay_keep` a kept point then stays
    while no heard point has a higher ``|rbar|`` (docs/capture.md §5.5: it fills fleet50's short edges)."""
    relay_pick_gain: float = 0.1
    """:attr:`relay_pick` ``"value"``: the fraction by which the most valuable heard point must beat the
    nearest one's ``|rbar|`` to be taken instead."""
    sweep_memory: bool = True
    """With :attr:`relay_keep` (whose state carries it), a blind robot in the lane sweeps the way its last
    relayed point or gap hint lay, not its parity's way: a robot whose kept point expired before it got
    there goes on towards it instead of turning back (the bow-cone cycle of docs/capture.md §3 b'', which
    left 1 of 1000 ship trials of seed 2 with a robot free; §5.6). Session 8."""
    gap_hints: bool = True
    """With the relay, an attached robot that verifies no free point on a side passes on, as a *hint*, the
    nearest point announced (or hinted) on that side by an attached neighbour beyond it, so a chain of
    attached robots tells where its far gaps are; a blind robot in the lane sweeps towards the nearer hint
    it hears (it lands only on points it or an announcer verifies). Fleet50 2.51 -> 2.1 x the bound
    (docs/capture.md §5.6). Session 8."""
    hint_hold_s: float | None = 3.0
    """With :attr:`sweep_memory` and :attr:`gap_hints`, a robot that swept towards a hint keeps that way for up
    to this long [s] after it last heard a point or hint on that side, while it hears hints only on the other
    side. A chain's hint blinks: an attached robot passes one on only if its neighbour beyond it announced one
    the round before, and while the gap at the chain's end is being filled the hints along the chain vanish
    for a round, at once. A blind robot then heard only the other side's hint and turned, then back: the last
    robot of fleet50 turned a median 7 times in the lane (8 trials), 3.2 m of its 10.2 m of arc. None: turn at
    once (session 8). Session 9: fleet50 2.13 -> 1.97 x the bound (docs/capture.md §5.7)."""
    name: str = "capture"

    def __post_init__(self) -> None:
        for key in ("gain_per_s", "alpha_per_s", "dock_speed_mps", "claim_fraction", "funnel", "approach_height",
                    "relay_keep_s"):
            if not getattr(self, key) > 0:
                raise ValueError(f"{key}: must be > 0, got {getattr(self, key)}")
        for key in ("speed_limit_mps", "spacing_tolerance_m", "hint_hold_s"):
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
        if self.relay_pick not in ("nearest", "value"):
            raise ValueError(f"relay_pick: must be 'nearest' or 'value', got {self.relay_pick!r}")
        if not self.relay_pick_gain >= 0:
            raise ValueError(f"relay_pick_gain: must be >= 0, got {self.relay_pick_gain}")
        if self.own_index is not None and not (isinstance(self.own_index, (int, np.integer)) and self.own_index >= 0):
            raise ValueError(f"own_index: must be an integer >= 0 or None, got {self.own_index!r}")

    def for_robot(self, index: int) -> "CaptureLaw":
        """This law for the robot numbered ``index`` evaluated as row 0 (a tug daemon: its fleet index)."""
        return replace(self, own_index=int(index))

    @property
    def hears_announcements(self) -> bool:
        """True when the one-robot form takes the neighbours' announcements (:attr:`relay`)."""
        return self.relay

    def announce(self, positions: NDArray[np.float64], attached: NDArray[np.bool_], hull: Hull, params: FieldParams,
                 groups: NDArray[np.int64] | None = None, heard: Announcements | None = None) -> Announcements | None:
        """What each attached robot announces from its own view (``law_capture_relay.announce``), for
        :meth:`velocities` of a later step; ``heard``: what the robots announced at a past step (the
        :attr:`gap_hints` pass on their neighbours' points). None without :attr:`relay`."""
        if not self.relay:
            return None
        return announce(self, positions, attached, hull, params, groups, heard)

    def announcement_of_one(self, own: NDArray[np.float64], neighbours: NDArray[np.float64],
                            neighbours_attached: NDArray[np.bool_], hull: Hull, params: FieldParams,
                            announcements: Any = None) -> tuple[float | None, float | None, float | None, float | None]:
        """``(ccw, cw, hint_ccw, hint_cw)``: what the attached robot at ``own`` announces (:meth:`announce`'s
        row 0, on floats; ``announcements``: what the neighbours announced, as for :meth:`velocity_of_one`);
        all None without :attr:`relay`."""
        if not self.relay:
            return None, None, None, None
        return capture_announcement_of_one(self, own, neighbours, neighbours_attached, hull, params, announcements)

    def spacing(self, params: FieldParams) -> tuple[float, float, float, float]:
        """``(c_safe, D, lane, claim)`` for these field parameters [m]: kept clearance, landing spacing
        (centre to centre), lane clearance, claim clearance."""
        tol = 0.2 * params.dmin if self.spacing_tolerance_m is None else self.spacing_tolerance_m
        pitch = params.dmin + 2.0 * params.robot_radius
        lane = self.lane_factor * pitch
        return max(params.dmin - tol, 0.0), pitch + self.landing_margin * params.dmin, lane, self.claim_fraction * lane

    def plan(self, positions: NDArray[np.float64], attached: NDArray[np.bool_], hull: Hull, params: FieldParams,
             groups: NDArray[np.int64] | None = None, announcements: Announcements | None = None,
             kept: KeptPoints | None = None, t_s: float = 0.0) -> Plan:
        """Every robot's landing decision, nominal velocity and safety half-planes (see :class:`Plan`);
        ``announcements`` (M rows): what each robot announced at a past step (:meth:`announce`), heard by
        its neighbours within range when :attr:`relay` (None: nothing heard); ``kept``: the previous step's
        :attr:`Plan.kept`, at time ``t_s`` [s] (:attr:`relay_keep`; None: nothing kept)."""
        p = np.asarray(positions, dtype=float).reshape(-1, 2)
        att = np.asarray(attached, dtype=bool).reshape(-1)
        n = len(p)
        rho = params.robot_radius
        c_safe, landing, lane, claim = self.spacing(params)
        perimeter = hull.perimeter

        proj, sd, e, s, edge, offset, ahead, behind = hull_view(hull, p, rho, landing)
        normal = proj.normal
        tangent = np.column_stack((-normal[:, 1], normal[:, 0]))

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
        x_right = hop_over_arcs(np.zeros(n), bm, lo, hi, True)
        x_left = hop_over_arcs(np.zeros(n), bm, lo, hi, False)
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
        sweep = np.where(self.robot_numbers(n, groups) % 2 == 1, -np.inf, np.inf) if self.sweep_by_parity else np.inf
        remember = self.relay and self.relay_keep and self.sweep_memory
        if remember and kept is not None:  # the way the last relayed point or hint lay
            sweep = np.where(kept.sweep != 0.0, np.copysign(np.inf, kept.sweep), sweep)
        hint = np.zeros(n)
        heard_ccw = heard_cw = np.zeros(n, dtype=bool)  # a point or hint heard on that side
        if self.relay and self.gap_hints and announcements is not None:  # towards the nearer far gap heard of
            d_ccw, d_cw = hint_distances(s, perimeter, me, ot, announcements)
            heard_ccw, heard_cw = np.isfinite(d_ccw), np.isfinite(d_cw)
            hint = hint_sides(d_ccw, d_cw)
            if remember and kept is not None and self.hint_hold_s is not None:  # the blinking chain (hint_hold_s)
                held = ((kept.sweep != 0.0) & (hint != 0.0) & (hint != kept.sweep)
                        & ~np.where(kept.sweep > 0.0, heard_ccw, heard_cw) & (t_s - kept.sweep_s < self.hint_hold_s))
                hint = np.where(held, kept.sweep, hint)
            sweep = np.where(hint != 0.0, np.copysign(np.inf, hint), sweep)
        blind = np.where(e > self.approach_height * lane, nearer, sweep)
        relayed = np.zeros(n, dtype=bool)
        heard, last_heard = np.full(n, np.nan), np.full(n, t_s)  # the relayed offset, and when it was heard
        if self.relay and (announcements is not None or (self.relay_keep and kept is not None)):  # one hop
            # in the lane only points in the own sweep direction (a robot that turned for a point the other
            # way could leave its announcer's range and turn back: a 2-step cycle seen at the ship's bow)
            side = (np.where(e > self.approach_height * lane, 0.0, np.sign(np.broadcast_to(sweep, (n,))))
                    if self.relay_own_side else None)
            by_value = self.relay_pick == "value"
            value_at = (lambda x: point_values(hull, s + np.nan_to_num(x))) if by_value else None  # noqa: E731
            if announcements is not None:
                heard = relayed_offsets(s, perimeter, me, ot, announcements, bm, lo, hi, self.relay_hop, side,
                                        self.relay_pick_gain if by_value else None, hull)
            if self.relay_keep and kept is not None:  # the point steered by last step, if still the nearest
                last = kept_offsets(s, perimeter, kept, t_s, self.relay_keep_s, bm, lo, hi, side)
                if by_value:  # still worth as much as what is heard (ties to the kept one: no turning between two)
                    still = value_at(last) >= value_at(heard) - VALUE_TIE
                else:  # nearer by more than the slack
                    still = np.abs(last) < np.abs(heard) - END_SLACK_M
                # the same point heard again (its coordinate can differ by a rounding step) is heard anew, not kept
                again = np.abs(np.nan_to_num(last) - np.nan_to_num(heard)) <= END_SLACK_M
                take_last = ~np.isnan(last) & (np.isnan(heard) | (still & ~again))
                heard = np.where(take_last, last, heard)
                last_heard = np.where(take_last, kept.heard_s, t_s)
            relayed = ~free_here & ~ok_r & ~ok_l & ~np.isnan(heard)
            blind = np.where(relayed, heard, blind)
        escape = np.where(go_r, x_right, np.where(ok_l, x_left, blind))
        delta = np.where(free_here, ascent, escape)
        if self.vertex_gain is not None:
            delta = self._better_vertex(hull, s, delta, free_here, go_r, ok_l, x_right, x_left, next_left, next_right,
                                        bm, lo, hi, params.neighbour_range, normal, sd, landing, rho, height)
        delta = np.nan_to_num(delta, posinf=_BIG, neginf=-_BIG)
        reach_delta = delta
        if self.corner_steer and rho > 0.0:
            reach_delta = delta + rho * self._corner_turn(hull, s, delta, normal, proj.on_edge)

        # ---- nominal: to the lane point above the landing point, down the funnel near it
        aim = np.sign(reach_delta) * np.maximum(np.abs(reach_delta) - self.landing_tolerance * params.dmin, 0.0)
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
        new_kept = None
        if self.relay and self.relay_keep:
            keeping = relayed & ~att
            point = np.where(keeping, heard, 0.0)
            way = np.zeros(n) if kept is None or not remember else kept.sweep
            if remember:
                way = np.where(relayed & (point != 0.0), np.sign(point), np.where(hint != 0.0, hint, way))
            confirmed = relayed | np.where(way > 0.0, heard_ccw, np.where(way < 0.0, heard_cw, False))
            since = np.full(n, -np.inf) if kept is None else kept.sweep_s
            new_kept = KeptPoints(np.where(keeping, np.mod(s + point, perimeter), 0.0), keeping & (point >= 0.0),
                                  keeping, np.where(keeping, last_heard, 0.0), np.where(att, 0.0, way),
                                  np.where(confirmed, t_s, since))
        return Plan(
            s=s, clearance=e, free_here=free_here, x_right=x_right, x_left=x_left, verified_right=ok_r,
            verified_left=ok_l, relayed=relayed & ~att, kept=new_kept, delta=delta, nominal=u,
            cons_robot=np.concatenate((me, free, free)),
            cons_normal=np.concatenate((np.column_stack((nx, ny)), normal[free], inward[free])),
            cons_bound=np.concatenate((
                pair_b,
                -(self.alpha_per_s * np.maximum(e[free], 0.0) + self.dock_speed_mps),
                -self.alpha_per_s * np.maximum(params.workspace_radius - rn[free] - rho, 0.0),
            )),
        )

    def velocities(self, positions: NDArray[np.float64], attached: NDArray[np.bool_], hull: Hull,
                   params: FieldParams, groups: NDArray[np.int64] | None = None,
                   announcements: Announcements | None = None) -> NDArray[np.float64]:
        """(M, 2) velocities [m/s]: :meth:`plan`'s nominal through the safety filter; attached robots get 0."""
        return self.steer(positions, attached, hull, params, groups, announcements)[0]

    def steer(self, positions: NDArray[np.float64], attached: NDArray[np.bool_], hull: Hull,
              params: FieldParams, groups: NDArray[np.int64] | None = None,
              announcements: Announcements | None = None, kept: KeptPoints | None = None,
              t_s: float = 0.0) -> tuple[NDArray[np.float64], KeptPoints | None]:
        """:meth:`velocities` with the relayed points kept between steps (:attr:`relay_keep`): takes the
        previous step's and returns this step's (:attr:`Plan.kept`; None without the option)."""
        p = np.asarray(positions, dtype=float).reshape(-1, 2)
        att = np.asarray(attached, dtype=bool).reshape(-1)
        if len(p) == 0:
            return np.zeros((0, 2)), None
        plan = self.plan(p, att, hull, params, groups, announcements, kept, t_s)
        u = safety_filter(plan.nominal, plan.cons_robot, plan.cons_normal, plan.cons_bound, self.passes)
        if self.speed_limit_mps is not None:
            u = saturate(u, self.speed_limit_mps)
        u[att] = 0.0
        return u, plan.kept

    def velocity_of_one(self, own: NDArray[np.float64], neighbours: NDArray[np.float64],
                        neighbours_attached: NDArray[np.bool_], hull: Hull, params: FieldParams,
                        field: tuple[float, NDArray[np.float64]] | None = None,
                        announcements: Any = None) -> NDArray[np.float64]:
        """:class:`~tugswarm.core.laws.OneRobotLaw`: row 0 of :meth:`velocities` (own robot first, never
        attached) on Python floats (``law_capture_one.py``: ~0.1 ms, not milliseconds); ``field`` is unused;
        ``announcements``: one ``(ccw, cw)`` pair (arc coordinates or None) per neighbour, what it announced
        (the batch's ``announcements`` rows 1..M), or None for none."""
        return np.array(capture_velocity_of_one(self, own, neighbours, neighbours_attached, hull, params,
                                                announcements=announcements))

    def steer_of_one(self, own: NDArray[np.float64], neighbours: NDArray[np.float64],
                     neighbours_attached: NDArray[np.bool_], hull: Hull, params: FieldParams,
                     announcements: Any = None, kept: tuple[float, bool, float, float, float] | None = None,
                     t_s: float = 0.0) -> tuple[NDArray[np.float64], tuple[float, bool, float, float, float] | None]:
        """:meth:`velocity_of_one` with the relayed point kept between steps (:attr:`relay_keep`): row 0 of
        :meth:`steer`; ``kept`` is ``(s, up, heard_s, sweep, sweep_s)`` or None, as returned the step before."""
        u, kept_now = capture_steer_of_one(self, own, neighbours, neighbours_attached, hull, params,
                                           announcements=announcements, kept=kept, t_s=t_s)
        return np.array(u), kept_now

    def _better_vertex(self, hull: Hull, s: NDArray[np.float64], delta: NDArray[np.float64], free_here: NDArray[np.bool_],
                       go_r: NDArray[np.bool_], ok_l: NDArray[np.bool_], x_right: NDArray[np.float64],
                       x_left: NDArray[np.float64], next_left: NDArray[np.float64], next_right: NDArray[np.float64],
                       bm: NDArray[np.int64], lo: NDArray[np.float64], hi: NDArray[np.float64],
                       reach: float, normal: NDArray[np.float64], sd: NDArray[np.float64], landing: float, rho: float,
                       height: float) -> NDArray[np.float64]:
        """A free vertex seen on the landing stretch instead of a much poorer chain end (grasp, third priority).

        The landing stretch is the free stretch the robot lands on: round its projection when it is free
        there, else beyond the verified end it heads for. Its local maxima of ``|rbar|`` are its vertices and
        its ends; the ascent (or escape) picks the nearest one, which may be a chain end in the middle of a
        long edge, ``|rbar|`` well below a free vertex a little further on. The best vertex of the stretch
        within ``reach`` of arc that the robot *verifies* (``sees_blockers``, as an escape end) replaces it
        when its ``|rbar|`` is higher by more than :attr:`vertex_gain`; of equal ones (a rectangle's four) the
        nearest. A verified point stays verified on the way, so the choice does not chatter. (Until session 7
        only the first vertex of highest ``|rbar|`` in the hull's order was checked: on a rectangle often the
        farther of two equal ones, unverifiable, while the nearer was free and verified.) (Taken on what the
        robot merely saw, a blocker just out of range of the vertex came into range after one step, the robot
        turned back to the other end of the stretch, lost the blocker from range and turned again: a 2-step
        cycle that left one ship trial of 1000 with a robot free for the whole 120 s.)
        """
        n, perimeter = len(s), hull.perimeter
        beyond_r, beyond_l = np.full(n, np.inf), np.full(n, -np.inf)
        m = lo >= x_right[bm]
        np.minimum.at(beyond_r, bm[m], lo[m])
        m = hi <= x_left[bm]
        np.maximum.at(beyond_l, bm[m], hi[m])
        esc_r = ~free_here & go_r
        esc_l = ~free_here & ~go_r & ok_l
        a = np.where(free_here, next_left, np.where(esc_r, x_right, np.where(esc_l, beyond_l, np.nan)))
        b = np.where(free_here, next_right, np.where(esc_r, beyond_r, np.where(esc_l, x_left, np.nan)))
        rel = np.mod(edge_starts(hull)[None, :] - s[:, None] + 0.5 * perimeter, perimeter) - 0.5 * perimeter
        with np.errstate(invalid="ignore"):
            inside = (rel > a[:, None]) & (rel < b[:, None]) & (np.abs(rel) <= reach)
        finite = np.isfinite(delta)
        pt, _, _ = boundary_at(hull, s + np.where(finite, delta, 0.0))
        base = np.hypot(pt[:, 0], pt[:, 1])
        vertex_value = np.hypot(hull.vertices[:, 0], hull.vertices[:, 1])
        better = inside & finite[:, None] & (vertex_value[None, :] > (base * (1.0 + self.vertex_gain))[:, None])
        if not better.any():
            return delta
        ri, ki = np.nonzero(better)
        x = rel[ri, ki]
        seen = np.where(x >= 0.0,
                        sees_blockers(hull, normal[ri], sd[ri], s[ri], x, +1, landing, rho, height, reach),
                        sees_blockers(hull, normal[ri], sd[ri], s[ri], x, -1, landing, rho, height, reach))
        ri, ki, x = ri[seen], ki[seen], x[seen]
        # the highest verified vertex; of equal ones (a rectangle's four) the nearest, then the first
        order = np.lexsort((ki, np.abs(x), -vertex_value[ki]))
        robots, first = np.unique(ri[order], return_index=True)
        out = delta.copy()
        out[robots] = x[order][first]
        return out

    def _corner_turn(self, hull: Hull, s: NDArray[np.float64], delta: NDArray[np.float64], normal: NDArray[np.float64],
                     on_edge: NDArray[np.bool_]) -> NDArray[np.float64]:
        """Angle [rad] (counter-clockwise +) still to turn round a vertex landing point to its best contact.

        A disc landing at a vertex touches it anywhere in the vertex's normal cone; its centre ``v + rho n``
        is farthest from the origin for ``n`` along ``v`` (clipped to the cone). The arc coordinate has no
        length inside the cone, so the landing offset is extended by ``rho`` times the turn from the normal
        on arrival (the robot's own inside the cone, else the arrival edge's) to that best normal; without
        it a robot stops on the cone's edge (with the dead band, 0.05 short of it: ``|r|`` 1.26 instead of
        1.40 at fleet6's corners). 0 where the landing point is not a vertex.
        """
        starts = edge_starts(hull)
        kk = len(starts)
        target = np.mod(s + np.where(np.abs(delta) < _BIG, delta, 0.0), hull.perimeter)
        gap = np.abs(np.mod(target[:, None] - starts[None, :] + 0.5 * hull.perimeter, hull.perimeter) - 0.5 * hull.perimeter)
        k = np.argmin(gap, axis=1)
        at_vertex = (gap[np.arange(len(s)), k] < 1e-9) & (np.abs(delta) < _BIG)
        n_in, n_out = hull.normals[(k - 1) % kk], hull.normals[k]  # edge ending at v, edge leaving v
        v = hull.vertices[k]
        ang = lambda a, b: np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])  # noqa: E731
        width = ang(n_in, n_out)  # the cone, counter-clockwise from n_in
        vn = np.hypot(v[:, 0], v[:, 1])
        v_hat = v / np.where(vn > 0.0, vn, 1.0)[:, None]
        best = np.clip(ang(n_in, v_hat), 0.0, width)  # angle of the best normal from n_in
        in_cone = ~on_edge & (delta == 0.0)
        arrive = np.where(in_cone, ang(n_in, normal), np.where(delta > 0.0, 0.0, width))
        arrive = np.clip(arrive, 0.0, width)
        return np.where(at_vertex, best - arrive, 0.0)

    def robot_numbers(self, n: int, groups: NDArray[np.int64] | None = None) -> NDArray[np.int64]:
        """(n,) each row's robot number: its index within its group, row 0 renumbered by :attr:`own_index`."""
        rank = _rank_in_group(n, groups)
        if self.own_index is not None and n:
            rank[0] = self.own_index
        return rank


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
