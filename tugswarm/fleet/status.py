"""Live fleet status: what a launch shows while it runs, from the fleet's own messages.

`FleetMonitor` takes decoded zenoh messages (each tug's `TugStatus` and `TugState`, the barge
bridge's status, the SITL's `SitlTruth`) and answers: tugs attached k/N, each tug's phase, the sum
of the field's potential phi over the tugs, the grasp quality q, the minimum separation between two
tugs, the elapsed sim time, and warnings. The live launcher feeds it from its zenoh subscriptions,
the lock-step engine from its in-memory bus: one monitor, so both show (and record) the same thing.

Where the numbers come from: positions, attachment and the barge pose are the SITL's ground truth
when there is one, else (real vehicles) the tugs' own published states, the barge bridge's pose and
the tugs' ATTACHED statuses. ``phi`` is
`tugswarm.core.field_batch.potential_batch` of the tug positions in the barge frame; ``q`` the
max-transfer metric (`tugswarm.core.grasp.max_transfer`) over the attached tugs' closest hull points; separation is the
closest pair's centre distance minus two ``field.robot_radius`` (comparable with ``field.dmin``).

`FleetMonitor.line` is one plain-text line (no cursor control, no colour), fit for a dumb terminal
and CI logs; the launcher prints one about every second. It also keeps every status it saw
(`FleetMonitor.statuses`), which the run directory stores as ``statuses.jsonl``.

No I/O, no clock: times are passed in (``now`` = the fleet's time of the caller).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tugswarm.core.bridge import BRIDGE_ID
from tugswarm.core.messages import BargePose, Phase, SitlTruth, TugState, TugStatus

__all__ = ["FleetMonitor", "View", "status_record", "ISSUER"]

ISSUER = "launcher"
"""The issuer id of the launcher's fleet commands (live and lock-step)."""

_SHORT = {Phase.CONNECTING: "CONN", Phase.WAITING: "WAIT", Phase.APPROACH: "APPR", Phase.ATTACHED: "ATT",
          Phase.HOLD: "HOLD", Phase.FAULT: "FAULT", Phase.OVERRIDDEN: "OVRD"}


def status_record(msg: TugStatus, received_t: float) -> dict[str, Any]:
    """A `TugStatus` as one JSON-able line of ``statuses.jsonl``."""
    return {"t": round(received_t, 6), "tug": msg.tug_id, "seq": msg.seq, "t_tug": msg.t, "phase": msg.phase.name,
            "health": int(msg.health), "reason": msg.reason, "dropped": msg.dropped, "rejected": msg.rejected,
            "stale": msg.stale}


@dataclass(frozen=True, slots=True)
class View:
    """What the status line shows at one moment."""

    t_s: float | None
    """Elapsed sim time (SITL truth), or the newest tug time without a SITL [s]."""
    attached: int
    total: int
    phases: dict[str, str]
    """Tug id -> phase name ("?" before its first status)."""
    phi_sum: float | None
    q: float | None
    min_separation_m: float | None
    warnings: tuple[str, ...]


@dataclass
class _Tug:
    status: TugStatus | None = None
    status_t: float | None = None
    state: TugState | None = None
    phases_seen: list[str] = field(default_factory=list)


class FleetMonitor:
    """Aggregates the fleet's messages (see the module doc).

    Args:
        config: the fleet config (hull, field, tug ids).
        silent_after_s: a tug with no status for this long (fleet time) is reported as silent.
    """

    def __init__(self, config: Any, *, silent_after_s: float | None = None) -> None:
        self.config = config
        self.ids = [t.id for t in config.tugs]
        self.tugs = {i: _Tug() for i in self.ids}
        self.truth: SitlTruth | None = None
        self.barge_pose: BargePose | None = None
        self.bridge: TugStatus | None = None
        self.statuses: list[dict[str, Any]] = []
        self.silent_after_s = silent_after_s if silent_after_s is not None else max(3.0, 3.0 / config.rates.status_hz)
        self.min_separation_seen_m: float | None = None
        self.extra_warnings: list[str] = []
        """Warnings from outside the fleet's messages (the supervisor's restarts...), shown once each."""

    # ------------------------------------------------------------------ input
    def on_message(self, msg: Any, t: float) -> None:
        """Take one decoded message received at fleet time ``t``."""
        if isinstance(msg, TugStatus):
            self.on_status(msg, t)
        elif isinstance(msg, TugState):
            tug = self.tugs.get(msg.tug_id)
            if tug is not None:
                tug.state = msg
        elif isinstance(msg, BargePose):
            self.barge_pose = msg
        elif isinstance(msg, SitlTruth):
            self.truth = msg
            sep = self._separation()
            if sep is not None and (self.min_separation_seen_m is None or sep < self.min_separation_seen_m):
                self.min_separation_seen_m = sep

    def on_status(self, msg: TugStatus, t: float) -> None:
        if msg.tug_id == BRIDGE_ID:
            self.bridge = msg
            return
        tug = self.tugs.get(msg.tug_id)
        if tug is None:
            return
        tug.status, tug.status_t = msg, t
        if not tug.phases_seen or tug.phases_seen[-1] != msg.phase.name:
            tug.phases_seen.append(msg.phase.name)
        self.statuses.append(status_record(msg, t))

    # ------------------------------------------------------------------ queries
    def phase(self, tug_id: str) -> Phase | None:
        status = self.tugs[tug_id].status
        return None if status is None else status.phase

    def all_in(self, *phases: Phase) -> bool:
        """True when every tug's last status is in one of ``phases``."""
        return all(self.phase(i) in phases for i in self.ids)

    def attached_flags(self) -> list[bool]:
        """Per tug: attached by SITL truth if there is one, else by its own state/status."""
        if self.truth is not None:
            by_id = {g.tug_id: g.attached for g in self.truth.tugs}
            return [bool(by_id.get(i, False)) for i in self.ids]
        return [self.phase(i) is Phase.ATTACHED for i in self.ids]

    def grasped(self) -> bool:
        """Every tug attached (SITL truth), or every tug's status ATTACHED (real vehicles)."""
        return bool(self.ids) and all(self.attached_flags())

    def _positions(self) -> tuple[np.ndarray, np.ndarray, float, float, float] | None:
        """(tug xy (N, 2) world, attached (N,), barge x, y, yaw) or None."""
        if self.truth is not None:
            by_id = {g.tug_id: g for g in self.truth.tugs}
            if not all(i in by_id for i in self.ids):
                return None
            xy = np.array([[by_id[i].x_m, by_id[i].y_m] for i in self.ids])
            return xy, np.array(self.attached_flags()), self.truth.barge_x_m, self.truth.barge_y_m, self.truth.barge_yaw_rad
        states = [self.tugs[i].state for i in self.ids]
        b = self.barge_pose
        if b is None or any(st is None for st in states):
            return None
        xy = np.array([[st.x_m, st.y_m] for st in states if st is not None])  # real vehicles: their estimates
        return xy, np.array(self.attached_flags()), b.x_m, b.y_m, b.yaw_rad

    def _separation(self) -> float | None:
        got = self._positions()
        if got is None or len(self.ids) < 2:
            return None
        xy = got[0]
        d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
        d[np.diag_indices(len(xy))] = np.inf
        return float(d.min()) - 2.0 * self.config.field.robot_radius

    def _phi_q(self) -> tuple[float | None, float | None]:
        got = self._positions()
        if got is None:
            return None, None
        from tugswarm.core.field_batch import potential_batch
        from tugswarm.core.grasp import max_transfer

        xy, att, bx, by, byaw = got
        c, s = math.cos(byaw), math.sin(byaw)
        d = xy - np.array([bx, by])
        body = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
        try:
            phi, _ = potential_batch(body, self.config.hull, self.config.field)
            phi_sum = float(np.sum(phi))
        except ValueError:
            phi_sum = None
        # q is over contact points; truth carries tug centres, so use each attached tug's closest
        # hull point (its bow contact, to within the bow's offset along the hull)
        contact = self.config.hull.closest_boundary_points(body).point
        return phi_sum, float(max_transfer(contact, att))

    def warnings(self, now: float) -> list[str]:
        """What needs a human's eye now (see the module doc)."""
        out: list[str] = []
        for i in self.ids:
            tug = self.tugs[i]
            st = tug.status
            if st is None:
                continue
            if tug.status_t is not None and now - tug.status_t > self.silent_after_s:
                out.append(f"{i} silent for {now - tug.status_t:.0f} s")
            elif st.phase in (Phase.FAULT, Phase.OVERRIDDEN) or (st.health and st.phase is not Phase.CONNECTING):
                out.append(f"{i} {st.phase.name}: {st.reason}")
        if self.bridge is not None and self.bridge.phase is Phase.FAULT:
            out.append(f"barge bridge: {self.bridge.reason}")
        if self.truth is not None and self.truth.incidents:
            out.append(f"{self.truth.incidents} SITL incident(s)")
        out += self.extra_warnings
        return out

    def view(self, now: float) -> View:
        phases = {i: (self.tugs[i].status.phase.name if self.tugs[i].status is not None else "?") for i in self.ids}
        t = self.truth.t if self.truth is not None else None
        if t is None:
            times = [self.tugs[i].status.t for i in self.ids if self.tugs[i].status is not None]
            t = max(times) if times else None
        phi, q = self._phi_q()
        return View(t, sum(self.attached_flags()), len(self.ids), phases, phi, q, self._separation(),
                    tuple(self.warnings(now)))

    def line(self, now: float) -> str:
        """One status line (plain text)."""
        v = self.view(now)
        parts = [f"t={v.t_s:7.1f} s" if v.t_s is not None else "t=      - s", f"attached {v.attached}/{v.total}"]
        parts.append(f"phi={v.phi_sum:.3g}" if v.phi_sum is not None else "phi=-")
        parts.append(f"q={v.q:.2f}" if v.q is not None else "q=-")
        parts.append(f"sep_min={v.min_separation_m:.2f} m" if v.min_separation_m is not None else "sep_min=-")
        if v.total <= 8:
            parts.append(" ".join(f"{i}:{_short(p)}" for i, p in v.phases.items()))
        else:
            counts: dict[str, int] = {}
            for p in v.phases.values():
                counts[_short(p)] = counts.get(_short(p), 0) + 1
            parts.append(" ".join(f"{k}:{n}" for k, n in sorted(counts.items())))
        text = "  ".join(parts)
        if v.warnings:
            shown = "; ".join(v.warnings[:4]) + (f"; +{len(v.warnings) - 4} more" if len(v.warnings) > 4 else "")
            text += f"  ! {shown}"
        return text


def _short(phase_name: str) -> str:
    try:
        return _SHORT[Phase[phase_name]]
    except KeyError:
        return phase_name
