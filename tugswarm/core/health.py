"""What is wrong with a tug right now, in a fixed order, and the counters its status reports.

`assess` turns the core's bookkeeping into an ordered list of `Condition` values: the first one is
the reason the status gives. Any condition blocks the approach (READY needs none) and, during an
approach, is a FAULT; the order below is the order a human should fix things in:

1. the autopilot link (no heartbeat for ``timeouts.link_s``);
2. the own position: no fix yet, the receiver reports no fix, the autopilot's EKF has no absolute
   position, no accepted fix for ``timeouts.own_position_s`` (a dropout, or every fix refused by the
   gate after a jump), no heading yet;
3. the barge pose: none yet, or no accepted pose for ``timeouts.barge_s`` (by its own fleet time);
4. a neighbour that went silent (or whose liveliness token vanished) while last seen within the
   field's range: we no longer know where a tug that matters is;
5. an invalid control output (a non-finite number, or a speed above the limit).

Counters: ``dropped`` (could not be decoded or was not for us: duplicates, out of radio range),
``rejected`` (failed validation or gating: NaN, absurd, 50 m jumps, payloads claiming our id),
``stale`` (arrived too late to be used: older than the track, or older than its timeout).

Pure: no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from tugswarm.core.kalman import Verdict
from tugswarm.core.messages import Health

if TYPE_CHECKING:
    from tugswarm.core.estimator import OwnEstimate
    from tugswarm.core.node import TugCore

__all__ = ["Health", "Condition", "Counters", "assess", "waiting_reason"]


@dataclass(frozen=True, slots=True)
class Condition:
    """One thing wrong: its health flag and a short reason for humans."""

    health: Health
    reason: str


class Counters:
    """Input counters by kind (``dropped``, ``rejected``, ``stale``) and by detailed key."""

    KINDS = ("dropped", "rejected", "stale")

    __slots__ = ("_totals", "_keys")

    def __init__(self) -> None:
        self._totals = dict.fromkeys(self.KINDS, 0)
        self._keys: dict[str, int] = {}

    def add(self, kind: str, key: str) -> None:
        if kind not in self._totals:
            raise ValueError(f"kind: must be one of {', '.join(self.KINDS)}, got {kind!r}")
        self._totals[kind] += 1
        name = f"{kind}.{key}"
        self._keys[name] = self._keys.get(name, 0) + 1

    def add_verdict(self, verdict: Verdict, what: str) -> None:
        """Count what a filter said of one measurement of ``what`` (``own``, ``heading``, ``barge``...):
        refused by the gate, or a restart after refusals, as ``rejected``; older than the filter, ``stale``."""
        if verdict is Verdict.GATED:
            self.add("rejected", f"{what}:gated")
        elif verdict is Verdict.OUT_OF_ORDER:
            self.add("stale", f"{what}:out_of_order")
        elif verdict is Verdict.RESET:
            self.add("rejected", f"{what}:reset")

    def total(self, kind: str) -> int:
        return self._totals[kind]

    def get(self, key: str) -> int:
        """The count of one detailed key, e.g. ``"rejected.own:gated"``."""
        return self._keys.get(key, 0)


def assess(core: TugCore, t: float, own: OwnEstimate | None, link_ok: bool) -> list[Condition]:
    """The conditions that hold at ``t``, in the order of the module doc."""
    out: list[Condition] = []
    timeouts = core.config.timeouts
    if not link_ok:
        age = "" if core._hb is None else f" for {t - core._hb.t:.1f} s"
        out.append(Condition(Health.LINK_LOST, f"autopilot link lost (no heartbeat{age})"))
    gps = core._gps
    if core._fix_t is None or own is None:
        out.append(Condition(Health.NO_OWN_FIX, "no own position yet"))
    elif gps is not None and (not gps.has_fix or t - gps.t > timeouts.own_position_s):
        out.append(Condition(Health.NO_OWN_FIX, "GPS has no fix"))
    elif core._ekf_ok is False:
        out.append(Condition(Health.NO_OWN_FIX, "autopilot EKF has no position"))
    elif t - core._fix_t > timeouts.own_position_s:
        gated = core.own.track is not None and core.own.track.rejects.get("fix", 0) > 0
        what = "own position rejected (jump)" if gated else "own position stale"
        out.append(Condition(Health.NO_OWN_FIX, f"{what} for {t - core._fix_t:.1f} s"))
    elif not own.heading_known:
        out.append(Condition(Health.NO_OWN_FIX, "no heading yet"))
    if core._barge_msg is None:
        out.append(Condition(Health.BARGE_STALE, "no barge pose yet"))
    elif t - core._barge_msg[1] > timeouts.barge_s:
        out.append(Condition(Health.BARGE_STALE, f"barge pose stale for {t - core._barge_msg[1]:.1f} s"))
    if own is not None:
        silent = core.neighbours.stale_near(t, own.position_m, core.field.neighbour_range)
        if silent:
            out.append(Condition(Health.NEIGHBOUR_STALE, f"neighbour {', '.join(silent)} silent within ds"))
    if core.control is not None and not core.control.valid:
        out.append(Condition(Health.ESTIMATOR, "invalid control output"))
    return out


def waiting_reason(conditions: list[Condition], started: bool, aborted: bool) -> str:
    """What a WAITING tug is waiting for."""
    if conditions:
        return f"waiting: {conditions[0].reason}"
    if aborted:
        return "aborted: waiting for a start command"
    return "ready" if started else "waiting for the start command"
