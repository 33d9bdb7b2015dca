"""The neighbour table: one track per other tug, by id, with staleness judged by event time.

What the table decides about an incoming `TugState` (an `Admission`), in this order:

1. SELF: a payload claiming to be *this* tug is rejected (a misconfigured or spoofing peer; using
   it would make the tug repel its own echo).
2. FUTURE / TOO_OLD: the message's fleet time ``t`` is more than ``max_clock_skew_s`` ahead of our
   receive time (clocks disagree: the contract is one fleet time base, see messages.py), or it is
   already older than the staleness timeout when it arrives.
3. OUT_OF_RANGE: the comms-range model: a tug farther than ``comms_range_m`` from our estimate is
   not heard (tests and studies emulate a radio with it; ``None`` = unlimited).
4. DUPLICATE (same seq and t as the last one) and OUT_OF_ORDER (not newer than the track): the
   message time, not the seq, orders messages, so a neighbour that restarts (seq back to 0) is
   still heard. The seq only tells a duplicate from a reordered message.
5. GATED / RESET: the track's Mahalanobis gate (estimator.py): a 50 m jump is refused; a jump
   that persists restarts the track.

Staleness: a track is stale when its last message is older than ``timeout_s`` (fleet time), or
when the neighbour's liveliness token went away (it vanished: noticed at once, not after the
timeout). A stale track whose *last known* position was within the field's range of us is
"stale near": the node holds for it, because the field no longer knows where that tug is. An
operator resume acknowledges the stale-near tracks: from then on they are kept in the field as
stationary obstacles at their last position (a tug whose daemon died is held by its autopilot: a
Rover boat loiters after 3 s without setpoints). A fresh message from that tug ends it.

Tracks are never forgotten: a dead tug's last position stays known, so approaching it later
still holds the tug. Iteration is always in sorted id order (replay must be exact).

Pure: no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from tugswarm.core.estimator import EstimatorParams, NeighbourTrack, TrackEstimate, Verdict
from tugswarm.core.messages import Phase as WirePhase
from tugswarm.core.messages import TugState

__all__ = ["NeighbourParams", "Admission", "Neighbour", "NeighbourTable"]


@dataclass(frozen=True, slots=True, kw_only=True)
class NeighbourParams:
    """How the table judges neighbours' messages."""

    timeout_s: float = 1.0
    """A track without a message for this long (fleet time) is stale."""
    comms_range_m: float | None = None
    """Tugs farther than this from our estimate are not heard; None = unlimited."""
    max_clock_skew_s: float = 0.5
    """A message stamped further ahead of our clock than this is refused (clocks disagree)."""

    def __post_init__(self) -> None:
        if not self.timeout_s > 0:
            raise ValueError(f"timeout_s: must be > 0, got {self.timeout_s!r}")
        if self.comms_range_m is not None and not self.comms_range_m > 0:
            raise ValueError(f"comms_range_m: must be > 0, got {self.comms_range_m!r}")
        if not self.max_clock_skew_s >= 0:
            raise ValueError(f"max_clock_skew_s: must be >= 0, got {self.max_clock_skew_s!r}")


class Admission(Enum):
    """The fate of one neighbour message, and which status counter it feeds."""

    ACCEPTED = "accepted"
    RESET = "reset"
    SELF = "self"
    FUTURE = "future"
    TOO_OLD = "too_old"
    OUT_OF_RANGE = "out_of_range"
    DUPLICATE = "duplicate"
    OUT_OF_ORDER = "out_of_order"
    GATED = "gated"

    @property
    def counter(self) -> str | None:
        """``"rejected"``, ``"stale"``, ``"dropped"`` or None (used)."""
        return _COUNTER[self]


_COUNTER: dict[Admission, str | None] = {
    Admission.ACCEPTED: None,
    Admission.RESET: None,
    Admission.SELF: "rejected",
    Admission.FUTURE: "rejected",
    Admission.GATED: "rejected",
    Admission.TOO_OLD: "stale",
    Admission.OUT_OF_ORDER: "stale",
    Admission.DUPLICATE: "dropped",
    Admission.OUT_OF_RANGE: "dropped",
}


class Neighbour:
    """One other tug: its track and what its last message said."""

    __slots__ = ("tug_id", "track", "seq", "msg_t", "phase", "attached", "yaw_rad", "relay", "alive", "acknowledged")

    def __init__(self, tug_id: str, track: NeighbourTrack, msg: TugState) -> None:
        self.tug_id = tug_id
        self.track = track
        self.alive = True
        self.acknowledged = False
        self._note(msg)

    def _note(self, msg: TugState) -> None:
        self.seq, self.msg_t = msg.seq, msg.t
        self.phase: WirePhase = msg.phase
        self.attached: bool = msg.attached
        self.yaw_rad: float = msg.yaw_rad
        self.relay: tuple[float | None, ...] = (msg.relay_ccw_m, msg.relay_cw_m, msg.hint_ccw_m, msg.hint_cw_m)

    def stale(self, t: float, timeout_s: float) -> bool:
        return (not self.alive) or t - self.track.t > timeout_s


def _xy(msg: TugState) -> tuple[tuple[float, float], tuple[float, float], tuple[tuple[float, float], ...]]:
    # Position, velocity and position covariance as the tracks take them. Plain tuples: every
    # neighbour message passes here, and NeighbourTrack builds its own arrays from the numbers.
    xy = msg.cov_xy_m2
    return (msg.x_m, msg.y_m), (msg.vx_mps, msg.vy_mps), ((msg.cov_xx_m2, xy), (xy, msg.cov_yy_m2))


def _finite(msg: TugState) -> bool:
    values = (msg.t, msg.x_m, msg.y_m, msg.vx_mps, msg.vy_mps, msg.cov_xx_m2, msg.cov_xy_m2, msg.cov_yy_m2, msg.yaw_rad)
    return all(map(math.isfinite, values))


class NeighbourTable:
    """Tracks of the other tugs, by id."""

    __slots__ = ("own_id", "params", "est_params", "_by_id")

    def __init__(self, own_id: str, params: NeighbourParams, est_params: EstimatorParams) -> None:
        self.own_id = own_id
        self.params = params
        self.est_params = est_params
        self._by_id: dict[str, Neighbour] = {}

    def __len__(self) -> int:
        return len(self._by_id)

    def get(self, tug_id: str) -> Neighbour | None:
        return self._by_id.get(tug_id)

    def ids(self) -> list[str]:
        return sorted(self._by_id)

    def receive(self, t: float, msg: TugState, own_position: np.ndarray | None) -> Admission:
        """Judge and (if admitted) fuse a neighbour's state received at ``t``."""
        p = self.params
        if msg.tug_id == self.own_id:
            return Admission.SELF
        if not _finite(msg):  # cannot be constructed normally; refuse anyway (defence in depth)
            return Admission.GATED
        if msg.t > t + p.max_clock_skew_s:
            return Admission.FUTURE
        if t - msg.t > p.timeout_s:
            return Admission.TOO_OLD
        pos, vel, cov = _xy(msg)
        if p.comms_range_m is not None and own_position is not None:
            if math.hypot(pos[0] - own_position[0], pos[1] - own_position[1]) > p.comms_range_m:
                return Admission.OUT_OF_RANGE
        entry = self._by_id.get(msg.tug_id)
        if entry is None:
            self._by_id[msg.tug_id] = Neighbour(msg.tug_id, NeighbourTrack(self.est_params, msg.t, pos, vel, cov), msg)
            return Admission.ACCEPTED
        if msg.seq == entry.seq and msg.t == entry.msg_t:
            return Admission.DUPLICATE
        if msg.t <= entry.track.t:
            return Admission.OUT_OF_ORDER
        verdict = entry.track.update(msg.t, pos, vel, cov)
        if not verdict.used:
            return Admission.GATED
        entry._note(msg)
        entry.alive = True
        entry.acknowledged = False
        return Admission.RESET if verdict is Verdict.RESET else Admission.ACCEPTED

    def liveliness(self, tug_id: str, alive: bool) -> None:
        """A neighbour's liveliness token appeared or vanished (a vanished one is stale at once)."""
        entry = self._by_id.get(tug_id)
        if entry is not None and not alive:
            entry.alive = False

    def fresh(self, t: float) -> list[tuple[str, TrackEstimate]]:
        """Every non-stale neighbour predicted to ``t``, by id."""
        timeout = self.params.timeout_s
        return [(i, e.track.estimate(t)) for i, e in sorted(self._by_id.items()) if not e.stale(t, timeout)]

    def stale_near(self, t: float, own_position: np.ndarray, range_m: float) -> list[str]:
        """Ids of stale, unacknowledged neighbours last seen within ``range_m`` of ``own_position``."""
        out = []
        ox, oy = own_position.tolist()
        for tug_id, e in sorted(self._by_id.items()):
            if e.acknowledged or not e.stale(t, self.params.timeout_s):
                continue
            x, y = e.track.last_position().tolist()
            if math.hypot(x - ox, y - oy) <= range_m:
                out.append(tug_id)
        return out

    def acknowledge_stale(self, t: float) -> list[str]:
        """Operator resume: keep every stale neighbour as a stationary obstacle. Returns their ids."""
        ids = []
        for tug_id, e in sorted(self._by_id.items()):
            if e.stale(t, self.params.timeout_s) and not e.acknowledged:
                e.acknowledged = True
                ids.append(tug_id)
        return ids

    def holds_still(self, tug_id: str) -> bool:
        """True if the neighbour says it is attached, or is a silent one kept as a stationary obstacle."""
        e = self._by_id[tug_id]
        return e.attached or e.acknowledged

    def announcement(self, tug_id: str, t: float) -> tuple[float | None, ...]:
        """What the neighbour's last state announced (the capture law's relay: free landing points and gap
        hints as arc coordinates, ``(ccw, cw, hint_ccw, hint_cw)``), all None once its track is stale: an announcement is only as
        good as the state it came with, and an acknowledged silent tug is an obstacle, not a witness. Only
        an attached tug's state counts (only an attached tug announces; a free one's view moves with it)."""
        e = self._by_id[tug_id]
        return (None,) * 4 if e.stale(t, self.params.timeout_s) or not e.attached else e.relay

    def field_positions(self, t: float, own_position: np.ndarray, range_m: float) -> tuple[list[str], np.ndarray]:
        """World positions of the neighbours the field must see: the paper's sensing model.

        Fresh tracks predicted to ``t`` (latency compensated) and acknowledged stale ones at their
        last position, those within ``range_m`` (centre to centre) of ``own_position`` only.

        Returns:
            ``(ids, positions)`` with positions of shape (M, 2), by id.
        """
        # Every tick, for every neighbour: on Python floats (the same arithmetic as
        # NeighbourTrack.position_at), one array at the end.
        timeout = self.params.timeout_s
        ox, oy = own_position.tolist()
        ids: list[str] = []
        rows: list[tuple[float, float]] = []
        for tug_id, e in sorted(self._by_id.items()):
            if e.stale(t, timeout):
                if not e.acknowledged:
                    continue
                x, y = e.track.last_position().tolist()
            else:
                x, y, vx, vy = e.track.track.x.tolist()
                dt = t - e.track.t
                if dt > 0.0:
                    x, y = x + vx * dt, y + vy * dt
            if math.hypot(x - ox, y - oy) <= range_m:
                ids.append(tug_id)
                rows.append((x, y))
        return ids, (np.array(rows) if rows else np.zeros((0, 2)))
