"""Conservative time sync for a live fleet: the SITL's sim clock waits for the slowest daemon.

Pure (times are passed in; the SITL node feeds it from zenoh callbacks, hence the lock is the
caller's business: `ProgressGate` itself holds no thread state).

Why: ``--speed X`` paces the SITL at X sim seconds per wall second, and every daemon follows its
published clock. A daemon that does not get the CPU for a while (a loaded machine; five times the
work per wall second at X = 5) reads its inputs late; meanwhile the other processes run on, so in
*sim* time its GPS and its neighbours' states look old and it faults ("neighbour silent", "own
position stale"), and the others see *its* states arrive late. The outcome then depends on X.

The fix is the classic conservative rule of parallel discrete-event simulation (a bounded lag,
Chandy-Misra style "lookahead"): every daemon already publishes its progress (each `TugState` and
`TugStatus` carries the sim time of the tick that produced it, the barge bridge's `BargePose` the
same), and the simulator does not step past ``min_i progress_i + max_lag_s``. A late daemon thus
stops sim time instead of falling behind it: inputs are never older than they would be at X = 1 by
more than the lag, whatever X and the machine's load; X is an upper bound on the speed.

Sources join with their first message of a 10 Hz stream (a tug's state, the bridge's pose: a daemon
still starting, which publishes only its 1 Hz status, holds nobody up; its statuses then count as
progress too) and leave when they have been
silent for ``drop_after_s`` of *wall* time (a daemon that died, or one that stopped ticking to shut
down): a dead daemon costs one stall of that length, then the fleet goes on without it, as it would
in the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ProgressGate", "GateStats"]


@dataclass(frozen=True, slots=True)
class GateStats:
    """What the gate did (for the SITL's exit report and the launch record)."""

    stalls: int
    """Times the sim clock waited for a source."""
    stalled_wall_s: float
    """Wall time spent waiting [s]."""
    dropped: int
    """Sources dropped for silence."""
    by_source: dict[str, int]
    """Stalls per source that was the slowest when the wait began."""


class ProgressGate:
    """Which sources the sim waits for, and whether it may step now.

    Args:
        max_lag_s: how far [sim s] the sim clock may run ahead of the slowest source's progress.
            Sources publish at 10 Hz of sim time, so this must exceed 0.1 s plus the delivery delay
            in sim time; it bounds the extra age of every input a daemon sees.
        drop_after_s: a source silent for this long [wall s] is no longer waited for.
    """

    def __init__(self, max_lag_s: float = 0.3, drop_after_s: float = 1.0) -> None:
        if not max_lag_s > 0:
            raise ValueError(f"max_lag_s: must be > 0, got {max_lag_s!r}")
        if not drop_after_s > 0:
            raise ValueError(f"drop_after_s: must be > 0, got {drop_after_s!r}")
        self.max_lag_s, self.drop_after_s = max_lag_s, drop_after_s
        self._progress: dict[str, tuple[float, float]] = {}  # source -> (sim t, wall t heard)
        self._stall_since: float | None = None
        self._stalls = 0
        self._stalled_wall_s = 0.0
        self._dropped = 0
        self._by_source: dict[str, int] = {}

    def progress(self, source: str, sim_t: float, wall_t: float, *, join: bool = True) -> None:
        """``source`` reports that it has ticked at sim time ``sim_t`` (heard at wall time ``wall_t``).

        Args:
            join: start waiting for ``source`` if it is not waited for yet (False: only update one
                that is, e.g. from a message of a slower stream).
        """
        if not math.isfinite(sim_t):
            return
        old = self._progress.get(source)
        if old is None and not join:
            return
        self._progress[source] = (sim_t if old is None else max(old[0], sim_t), wall_t)

    def gone(self, source: str) -> None:
        """``source`` left (its liveliness token went away): stop waiting for it."""
        self._progress.pop(source, None)

    def slowest(self, wall_t: float) -> tuple[str, float] | None:
        """The live source furthest behind and its progress (silent ones are dropped first)."""
        for source, (_t, heard) in list(self._progress.items()):
            if wall_t - heard > self.drop_after_s:
                del self._progress[source]
                self._dropped += 1
        if not self._progress:
            return None
        source = min(self._progress, key=lambda s: (self._progress[s][0], s))
        return source, self._progress[source][0]

    def may_step(self, sim_t: float, wall_t: float) -> bool:
        """True if the sim may step from ``sim_t`` now; keeps the stall statistics."""
        slow = self.slowest(wall_t)
        ok = slow is None or sim_t <= slow[1] + self.max_lag_s
        if ok:
            if self._stall_since is not None:
                self._stalled_wall_s += max(wall_t - self._stall_since, 0.0)
                self._stall_since = None
        elif self._stall_since is None:
            assert slow is not None
            self._stall_since = wall_t
            self._stalls += 1
            self._by_source[slow[0]] = self._by_source.get(slow[0], 0) + 1
        return ok

    @property
    def stalled(self) -> bool:
        """True while the sim waits."""
        return self._stall_since is not None

    @property
    def sources(self) -> list[str]:
        """The sources currently waited for."""
        return sorted(self._progress)

    def stats(self, wall_t: float) -> GateStats:
        """The statistics so far (an ongoing stall counted up to ``wall_t``)."""
        ongoing = wall_t - self._stall_since if self._stall_since is not None else 0.0
        return GateStats(stalls=self._stalls, stalled_wall_s=self._stalled_wall_s + max(ongoing, 0.0),
                         dropped=self._dropped, by_source=dict(sorted(self._by_source.items())))
