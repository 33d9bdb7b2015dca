"""The ``capture`` law's one-hop relay, batch form: what attached robots announce, and who takes it.

A robot in the lane that verifies no free end of its own blocked arc searches blind (docs/capture.md §2 L,
§5): it sees ``ds`` of a hull many times longer. An attached robot, which holds still on the hull, sees the
hull beside it; with the relay (:attr:`CaptureLaw.relay <tugswarm.core.law_capture.CaptureLaw.relay>`) it
*announces* the nearest free landing point on each side of itself that it verifies from its own view
(:func:`announce`), and a free robot with no verified end of its own takes, instead of its blind choice,
the nearest point announced by a neighbour within its range that is not blocked in its own view
(:func:`relayed_offsets`). One hop: an announced point is the announcer's own observation, never forwarded.
The exception is the gap hint (:attr:`CaptureLaw.gap_hints <tugswarm.core.law_capture.CaptureLaw.gap_hints>`,
:func:`chain_hints`): on a side where it verifies nothing, an attached robot passes on the nearest point an
attached neighbour beyond it announced or hinted, so a chain tells its far gaps hop by hop; a listener only
chooses its sweep side by the hints (:func:`hint_distances`, :func:`hint_sides`), it never lands on one.
An announced point the listener sees taken meanwhile (announcements are a state period old) is moved on,
in the direction it was announced, past the blocked arcs the listener sees (:attr:`CaptureLaw.relay_hop
<tugswarm.core.law_capture.CaptureLaw.relay_hop>`; without it the point is dropped).

The announcer's view: its own position and its neighbours within ``neighbour_range``. Every attached or
committed neighbour (clearance below the claim height) blocks, whatever the order (a free robot's order
``(e_j, j) < (e_i, i)`` would not apply to an attached announcer, which lands nowhere), and so does the
announcer itself. From the own blocked arc it hops over chained arcs to the nearest free points both ways
and announces each one it verifies (``sees_blockers`` from its own position, as a free robot verifies an
end).

Announcements are arc coordinates (counter-clockwise from vertex 0, in ``[0, perimeter)``) with validity
flags: what a tug-state payload carries (``TugState.relay_ccw_m``/``relay_cw_m``). A daemon hears them one
state period late; the study uses the announcements of a past step likewise
(:class:`tugswarm.core.swarm.SwarmParams` ``announce_period_s``/``announce_delay_s``).
``law_capture_one.py`` has the one-robot forms (:func:`~tugswarm.core.law_capture_one.capture_announcement_of_one`
and the listener inside ``capture_velocity_of_one``); tests/core/test_law_capture_relay.py checks that the
two agree. Pure: numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from tugswarm.core.field_batch import neighbour_pairs
from tugswarm.core.field_params import FieldParams
from tugswarm.core.geometry import Hull
from tugswarm.core.law_capture_arcs import (END_SLACK_M, KEEP_EPS_S, VALUE_TIE, boundary_at, hop_over_arcs, hull_view,
                                            sees_blockers)

if TYPE_CHECKING:
    from tugswarm.core.law_capture import CaptureLaw

__all__ = ["Announcements", "KeptPoints", "announce", "chain_hints", "hint_distances", "hint_sides", "kept_offsets", "point_values",
           "relayed_offsets", "END_SLACK_M", "VALUE_TIE"]


class _RobotRows:
    """Per-robot arrays, one field each, all of length M: select rows, or replace them in a copy."""

    __slots__ = ()

    def __len__(self) -> int:
        return len(getattr(self, fields(self)[0].name))  # type: ignore[arg-type]

    def take(self, rows: NDArray[np.int64]) -> Any:
        """The entries of ``rows``, in that order."""
        return type(self)(*(getattr(self, f.name)[rows] for f in fields(self)))  # type: ignore[arg-type]

    def put(self, rows: NDArray[np.int64], other: Any) -> Any:
        """A copy with ``rows`` replaced by ``other``'s entries (same length as ``rows``)."""
        out = type(self)(*(getattr(self, f.name).copy() for f in fields(self)))  # type: ignore[arg-type]
        for f in fields(self):  # type: ignore[arg-type]
            getattr(out, f.name)[rows] = getattr(other, f.name)
        return out


@dataclass(frozen=True, slots=True, eq=False)
class Announcements(_RobotRows):
    """Per robot (arrays of length M): the announced free points, arc coordinates [m] and validity.

    ``s_*``/``ok_*``: the points the announcer verifies from its own view (a listener may land there).
    ``hint_*``/``hint_ok_*`` (:attr:`CaptureLaw.gap_hints <tugswarm.core.law_capture.CaptureLaw.gap_hints>`),
    only on a side with no verified point: the nearest free point on that side that an attached neighbour
    beyond it announced, verified or hinted in turn (a chain's far gap; a listener sweeps towards it, never
    lands on it unverified). An invalid entry's coordinate is 0.0 (never NaN: it goes on the wire). Only
    attached robots announce.
    """

    s_ccw: NDArray[np.float64]
    s_cw: NDArray[np.float64]
    ok_ccw: NDArray[np.bool_]
    ok_cw: NDArray[np.bool_]
    hint_ccw: NDArray[np.float64]
    hint_cw: NDArray[np.float64]
    hint_ok_ccw: NDArray[np.bool_]
    hint_ok_cw: NDArray[np.bool_]

    @staticmethod
    def none(n: int) -> "Announcements":
        """Nothing announced by any of ``n`` robots."""
        return Announcements(np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool),
                             np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool))

    def known(self, up: bool) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Per robot the point it announced on the counter-clockwise (``up``) or clockwise side, verified or
        else hinted, and whether there is one."""
        if up:
            return np.where(self.ok_ccw, self.s_ccw, self.hint_ccw), self.ok_ccw | self.hint_ok_ccw
        return np.where(self.ok_cw, self.s_cw, self.hint_cw), self.ok_cw | self.hint_ok_cw

    @staticmethod
    def verified(s_ccw: NDArray[np.float64], s_cw: NDArray[np.float64], ok_ccw: NDArray[np.bool_],
                 ok_cw: NDArray[np.bool_]) -> "Announcements":
        """Verified points only, no hints."""
        n = len(s_ccw)
        return Announcements(s_ccw, s_cw, ok_ccw, ok_cw, np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool),
                             np.zeros(n, dtype=bool))

@dataclass(frozen=True, slots=True, eq=False)
class KeptPoints(_RobotRows):
    """Per robot (arrays of length M): the relayed landing point it steered by at its last step
    (:attr:`CaptureLaw.relay_keep <tugswarm.core.law_capture.CaptureLaw.relay_keep>`).

    ``s`` the arc coordinate [m] (0.0 where ``ok`` is false), ``up`` true when the point lay
    counter-clockwise of the robot, ``heard_s`` the time [s] the point was last heard from a neighbour;
    ``sweep`` the direction (+1 counter-clockwise, -1 clockwise, 0 none yet) of the last relayed point or
    gap hint the robot steered by (:attr:`CaptureLaw.sweep_memory
    <tugswarm.core.law_capture.CaptureLaw.sweep_memory>`), kept after the point itself is dropped;
    ``sweep_s`` the time [s] a relayed point or a hint on that side was last heard (-inf: never;
    :attr:`CaptureLaw.hint_hold_s <tugswarm.core.law_capture.CaptureLaw.hint_hold_s>`).
    """

    s: NDArray[np.float64]
    up: NDArray[np.bool_]
    ok: NDArray[np.bool_]
    heard_s: NDArray[np.float64]
    sweep: NDArray[np.float64]
    sweep_s: NDArray[np.float64]

    @staticmethod
    def none(n: int) -> "KeptPoints":
        """No point kept by any of ``n`` robots."""
        return KeptPoints(np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool), np.zeros(n), np.zeros(n),
                          np.full(n, -np.inf))


def announce(law: "CaptureLaw", positions: NDArray[np.float64], attached: NDArray[np.bool_], hull: Hull,
             params: FieldParams, groups: NDArray[np.int64] | None = None,
             heard: Announcements | None = None) -> Announcements:
    """What every attached robot announces from its own view (module doc); free robots announce nothing.
    ``heard``: what each robot announced at a past step, for the gap hints (:func:`chain_hints`)."""
    p = np.asarray(positions, dtype=float).reshape(-1, 2)
    att = np.asarray(attached, dtype=bool).reshape(-1)
    n = len(p)
    out = Announcements.none(n)
    if not att.any():
        return out
    rho = params.robot_radius
    _, landing, _, claim = law.spacing(params)
    perimeter = hull.perimeter
    proj, sd, e, s, _, _, ahead, behind = hull_view(hull, p, rho, landing)
    if groups is None:
        pi, pj, _, _, _ = neighbour_pairs(p, params)
    else:
        from tugswarm.core.laws import grouped_pairs  # here: laws.py imports the capture law at its end

        pi, pj, _, _, _ = grouped_pairs(p, np.asarray(groups, dtype=np.int64), params)
    me, ot = np.concatenate((pi, pj)), np.concatenate((pj, pi))
    sel = att[me] & (att[ot] | (e[ot] < claim))
    bm, bo = me[sel], ot[sel]
    rel = np.mod(s[bo] - s[bm] + 0.5 * perimeter, perimeter) - 0.5 * perimeter
    lo, hi = rel - behind[bo], rel + ahead[bo]
    # the announcer blocks its own projection: start from the ends of its own arc
    x_ccw = hop_over_arcs(np.where(att, ahead, 0.0), bm, lo, hi, True)
    x_cw = hop_over_arcs(np.where(att, -behind, 0.0), bm, lo, hi, False)
    rows = np.flatnonzero(att)
    height = law.verify_slack * claim
    reach = params.neighbour_range
    nrm, sdr, sr = proj.normal[rows], sd[rows], s[rows]
    ok_ccw = sees_blockers(hull, nrm, sdr, sr, x_ccw[rows], +1, landing, rho, height, reach)
    ok_cw = sees_blockers(hull, nrm, sdr, sr, x_cw[rows], -1, landing, rho, height, reach)
    out.ok_ccw[rows], out.ok_cw[rows] = ok_ccw, ok_cw
    out.s_ccw[rows] = np.where(ok_ccw, np.mod(sr + x_ccw[rows], perimeter), 0.0)
    out.s_cw[rows] = np.where(ok_cw, np.mod(sr + x_cw[rows], perimeter), 0.0)
    if law.gap_hints and heard is not None:
        chain = att[bo]
        chain_hints(out, s, perimeter, att, bm[chain], bo[chain], rel[chain], heard)
    return out


def chain_hints(out: Announcements, s: NDArray[np.float64], perimeter: float, att: NDArray[np.bool_],
                bm: NDArray[np.int64], bo: NDArray[np.int64], rel: NDArray[np.float64], heard: Announcements) -> None:
    """Fill ``out``'s hints in place: on each side where attached robot ``bm`` verifies no point, the nearest
    point (verified or hinted) that an attached neighbour ``bo`` on that side (arc offset ``rel``) announced
    beyond itself, so a hint only ever moves away from its source and never circles back."""
    for up, s_own, ok_own, s_hint, ok_hint in ((True, out.s_ccw, out.ok_ccw, out.hint_ccw, out.hint_ok_ccw),
                                              (False, out.s_cw, out.ok_cw, out.hint_cw, out.hint_ok_cw)):
        point, known = heard.known(up)
        side = (rel > 0.0) if up else (rel < 0.0)
        m = side & known[bo]
        mi, mo, mr = bm[m], bo[m], rel[m]
        dist = _travelled(s[mi], point[mo], perimeter, up)
        beyond = dist > np.abs(mr)
        best = np.full(len(s), np.inf)
        np.minimum.at(best, mi[beyond], dist[beyond])
        use = att & ~ok_own & np.isfinite(best)
        s_hint[use] = np.mod(s[use] + (best[use] if up else -best[use]), perimeter)
        ok_hint[use] = True


def hint_distances(s: NDArray[np.float64], perimeter: float, me: NDArray[np.int64], ot: NDArray[np.int64],
                   heard: Announcements) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(M,) twice: per listener the arc to the nearest point its neighbours ``ot`` announced or hinted
    counter-clockwise and clockwise of it (travelling the way it was announced); inf where it heard none."""
    d_ccw, d_cw = np.full(len(s), np.inf), np.full(len(s), np.inf)
    for up, dist in ((True, d_ccw), (False, d_cw)):
        point, known = heard.known(up)
        m = known[ot]
        np.minimum.at(dist, me[m], _travelled(s[me[m]], point[ot[m]], perimeter, up))
    return d_ccw, d_cw


def hint_sides(d_ccw: NDArray[np.float64], d_cw: NDArray[np.float64]) -> NDArray[np.float64]:
    """(M,) per listener +1 / -1 when the nearest point its neighbours announced or hinted lies counter-clockwise
    / clockwise of it, 0 when it heard none, from its :func:`hint_distances`."""
    return np.where(np.isinf(d_ccw) & np.isinf(d_cw), 0.0, np.where(d_ccw <= d_cw, 1.0, -1.0))


def _travelled(s_from: NDArray[np.float64], point: NDArray[np.float64], perimeter: float, up: bool) -> NDArray[np.float64]:
    """The arc [m] from ``s_from`` to ``point`` going counter-clockwise (``up``) or clockwise, in ``[0, perimeter)``."""
    return np.mod(point - s_from, perimeter) if up else np.mod(s_from - point, perimeter)


def point_values(hull: Hull, s: NDArray[np.float64]) -> NDArray[np.float64]:
    """``|rbar|`` [m] of the boundary points at arc coordinates ``s``: what the grasp ascent climbs."""
    point, _, _ = boundary_at(hull, s)
    return np.hypot(point[:, 0], point[:, 1])


def relayed_offsets(s: NDArray[np.float64], perimeter: float, me: NDArray[np.int64], ot: NDArray[np.int64],
                    heard: Announcements, bm: NDArray[np.int64], lo: NDArray[np.float64],
                    hi: NDArray[np.float64], hop: bool = True,
                    side: NDArray[np.float64] | None = None, pick_gain: float | None = None,
                    hull: Hull | None = None) -> NDArray[np.float64]:
    """(M,) per robot the arc offset of the nearest announced point it may take; NaN where there is none.

    Args:
        s: (M,) the robots' arc coordinates.
        me, ot: directed neighbour pairs (listener, announcer) within range (the plan's, free listeners).
        heard: (M,) the announcements the listeners have (a past step's: module doc).
        bm, lo, hi: each listener's blocked arcs ``(lo, hi)``, relative to its own projection.

    An announced point strictly inside one of the listener's own blocked arcs (beyond
    :data:`END_SLACK_M`) has been taken since it was announced, as far as the listener sees: with ``hop``
    the listener hops from it, in the direction it was announced (counter-clockwise for a ``ccw`` point),
    over the blocked arcs it sees to the next point free in its view (what the announcer will announce a
    state period later, if it verifies it); without, the point is dropped. ``side`` (M,): +1 / -1 keeps
    only the points counter-clockwise / clockwise of the listener (its sweep direction), 0 either (None:
    0 for all). The nearest of the rest wins; of two at the same distance either way, the
    counter-clockwise one. With ``pick_gain`` (and the ``hull``: ``relay_pick = "value"``) the most valuable
    of the rest (highest ``|rbar|`` within :data:`VALUE_TIE`, the nearest of those as above) wins instead
    where its ``|rbar|`` beats the nearest one's by more than that fraction.
    """
    n = len(s)
    cand_i, cand_x, cand_up = [], [], []
    for s_ann, ok, up in ((heard.s_ccw, heard.ok_ccw, True), (heard.s_cw, heard.ok_cw, False)):
        m = ok[ot]
        cand_i.append(me[m])
        cand_x.append(np.mod(s_ann[ot[m]] - s[me[m]] + 0.5 * perimeter, perimeter) - 0.5 * perimeter)
        cand_up.append(np.full(len(cand_i[-1]), up))
    ci, cx, cup = np.concatenate(cand_i), np.concatenate(cand_x), np.concatenate(cand_up)
    if len(ci) == 0:
        return np.full(n, np.nan)
    if len(bm):  # the listener's blocked arcs round each candidate: pairs (candidate rep, arc)
        order = np.argsort(bm, kind="stable")
        first = np.searchsorted(bm[order], ci, side="left")
        count = np.searchsorted(bm[order], ci, side="right") - first
        rep = np.repeat(np.arange(len(ci)), count)
        within = np.arange(len(rep)) - np.repeat(np.cumsum(count) - count, count)
        arc = order[first[rep] + within]
        for _ in range(len(arc) + 1 if hop else 0):  # hop beyond taken points (each round passes an arc)
            cover = (lo[arc] + END_SLACK_M < cx[rep]) & (cx[rep] < hi[arc] - END_SLACK_M)
            if not cover.any():
                break
            up, down = cover & cup[rep], cover & ~cup[rep]
            np.maximum.at(cx, rep[up], hi[arc[up]])
            np.minimum.at(cx, rep[down], lo[arc[down]])
        inside = (lo[arc] + END_SLACK_M < cx[rep]) & (cx[rep] < hi[arc] - END_SLACK_M)
        taken = np.zeros(len(ci), dtype=bool)
        taken[rep[inside]] = True
        ci, cx = ci[~taken], cx[~taken]
    if side is not None:  # only points on the listener's own side (0: either, and a point right here)
        keep = (side[ci] == 0.0) | (np.sign(cx) == side[ci]) | (cx == 0.0)
        ci, cx = ci[keep], cx[keep]
    nearest = _nearest(n, ci, cx)
    if pick_gain is None or hull is None or len(ci) == 0:
        return nearest
    value = point_values(hull, s[ci] + cx)
    top = np.full(n, -np.inf)
    np.maximum.at(top, ci, value)
    keep = value >= top[ci] - VALUE_TIE
    valuable = _nearest(n, ci[keep], cx[keep])
    worth = ~np.isnan(valuable) & (point_values(hull, s + np.nan_to_num(valuable))
                                   > point_values(hull, s + np.nan_to_num(nearest)) * (1.0 + pick_gain))
    return np.where(worth, valuable, nearest)


def _nearest(n: int, ci: NDArray[np.int64], cx: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n,) per robot the candidate offset ``cx`` of robot ``ci`` nearest to it (of two at the same distance
    either way, the counter-clockwise one); NaN where it has none."""
    best = np.full(n, np.nan)
    dist = np.full(n, np.inf)
    np.minimum.at(dist, ci, np.abs(cx))
    nearest = np.abs(cx) == dist[ci]
    np.fmax.at(best, ci[nearest], cx[nearest])  # fmax: NaN (none yet) loses to any value
    return best


def kept_offsets(s: NDArray[np.float64], perimeter: float, kept: KeptPoints, t_s: float, keep_s: float,
                 bm: NDArray[np.int64], lo: NDArray[np.float64], hi: NDArray[np.float64],
                 side: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """(M,) per robot the arc offset of its kept point, moved on (in the direction it lay) past the blocked
    arcs the robot sees if it has been taken; NaN where none is kept, it was last heard ``keep_s`` or more
    before ``t_s``, it is taken with nothing free beyond in view, or it is not on the robot's ``side``
    (:func:`relayed_offsets`)."""
    rows = np.flatnonzero(kept.ok & (t_s - kept.heard_s < keep_s - KEEP_EPS_S))
    as_heard = Announcements.verified(np.where(kept.up, kept.s, 0.0), np.where(kept.up, 0.0, kept.s),
                                      kept.ok & kept.up, kept.ok & ~kept.up)
    return relayed_offsets(s, perimeter, rows, rows, as_heard, bm, lo, hi, True, side)
