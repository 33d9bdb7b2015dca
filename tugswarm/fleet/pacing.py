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

**Sync points** (``sync_timeout_s > 0``): the lag bounds how *old* a daemon's inputs are, but not
the sim-time delay of its position -> setpoint loop, which is a wall-clock delay times X (a daemon
that answers 4 ms after its position answers 4 ms of sim time later at X = 1 and 20 ms at X = 5, and
the autopilot then uses the setpoint one 20 ms loop later or not). So when the SITL sends a tug its
own position at ``t`` (the daemon ticks on it), it sets a sync point: `sync`; the SITL has frozen the
fleet's clock at ``t`` just before, and the world does not step until that daemon has been heard
(a state or status, each stamped with its tick time) from a tick at or after ``t``. The daemon thus
reads its position, ticks and answers at sim time ``t`` exactly, and its setpoint reaches the
autopilot before the next step, whatever X and the load: the closed loop is the same in sim time.
A sync point that is not met within ``sync_timeout_s`` of wall time (a tick that publishes nothing,
a skipped position) is given up and counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ProgressGate", "GateStats", "StartHold", "sync_time", "start_time", "SYNC_EPSILON_S", "SYNC_STRETCH",
           "START_NOT_BEFORE_S", "START_GRID_S", "START_PHASE_S", "START_TOLERANCE_S"]

START_NOT_BEFORE_S = 5.0
"""The launcher's START goes out at this sim time or later (`start_time`)."""
START_GRID_S = 1.0
"""... on this grid of sim time ..."""
START_PHASE_S = 0.06
"""... this far past it: halfway between two 10 Hz telemetry instants (polled 10 ms past each 0.1 s)."""
START_TOLERANCE_S = 1e-6
"""A sim time this close below the START instant counts as at it (the SITL's step times are summed floats)."""


def start_time(ready_t: float) -> float:
    """When the launcher sends START to a fleet that got ready at sim time ``ready_t``.

    The world's noise is drawn step by step, so a fleet that starts at another sim time meets another
    realisation of it (and the capture law's landing choice depends on it: lock-step runs of one seed
    with START 1 s apart land up to 2 cm apart, and one tug circled for 40 s in one of them). A live
    fleet gets ready at a time that depends on how fast its processes start (wall time) and on X,
    so the launcher waits for a fixed instant: ``START_NOT_BEFORE_S`` (plus the phase), or the next
    point of the grid if the fleet was ready later. Halfway between telemetry instants, the command
    reaches every daemon between two of its ticks, so they all begin on the same one.
    """
    k = max(START_NOT_BEFORE_S, math.ceil((ready_t - START_PHASE_S) / START_GRID_S - 1e-9) * START_GRID_S)
    return k + START_PHASE_S

SYNC_EPSILON_S = 1e-6
"""A sync point's frozen clock stands this far past the position's sim time (`sync_time`)..."""
SYNC_STRETCH = 1e-8
"""... plus this fraction of it (10 ns per second: 1 ns per 0.1 s position period)."""


def sync_time(sim_t: float) -> float:
    """The sim time at which the clock is frozen for a position sent at ``sim_t``.

    Not ``sim_t`` itself: a daemon's tick scheduler (`tugswarm.shell.TickScheduler`) mirrors its
    core's next setpoint due time ``N`` (its last tick + 0.1 s, summed in floats) and, for a position
    that arrives up to 3 ms before ``N``, waits for the clock to reach ``N``. Frozen exactly on the
    position grid, ``N - t`` would be a rounding error of either sign, and a clock frozen one ulp
    before ``N`` never reaches it. Stretched, consecutive sync times of a tug are 0.1 s + 1 ns
    apart, so ``N`` (the previous one + 0.1 s) is always behind and the daemon ticks at once.
    """
    return sim_t * (1.0 + SYNC_STRETCH) + SYNC_EPSILON_S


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
    syncs: int = 0
    """Sync points set (`ProgressGate.sync`)."""
    syncs_exact: int = 0
    """Sync points met by a tick at exactly the sync time (the daemon saw the frozen clock)."""
    sync_timeouts: int = 0
    """Sync points given up after ``sync_timeout_s``."""
    sync_wall_s: float = 0.0
    """Wall time the sim waited with a sync point pending [s]."""


class ProgressGate:
    """Which sources the sim waits for, and whether it may step now.

    Args:
        max_lag_s: how far [sim s] the sim clock may run ahead of the slowest source's progress.
            Sources publish at 10 Hz of sim time, so this must exceed 0.1 s plus the delivery delay
            in sim time; it bounds the extra age of every input a daemon sees.
        drop_after_s: a source silent for this long [wall s] is no longer waited for.
        sync_timeout_s: the longest a sync point is waited for [wall s]; 0 = no sync points.
    """

    SYNC_TOLERANCE_S = 1e-9
    """A tick this much before a sync time still meets it (float rounding)."""

    def __init__(self, max_lag_s: float = 0.3, drop_after_s: float = 1.0, sync_timeout_s: float = 0.0) -> None:
        if not max_lag_s > 0:
            raise ValueError(f"max_lag_s: must be > 0, got {max_lag_s!r}")
        if not drop_after_s > 0:
            raise ValueError(f"drop_after_s: must be > 0, got {drop_after_s!r}")
        if not sync_timeout_s >= 0:
            raise ValueError(f"sync_timeout_s: must be >= 0, got {sync_timeout_s!r}")
        self.max_lag_s, self.drop_after_s, self.sync_timeout_s = max_lag_s, drop_after_s, sync_timeout_s
        self._syncs: dict[str, tuple[float, float]] = {}  # source -> (sync sim t, wall t set)
        self._sync_counts = {"set": 0, "exact": 0, "timeouts": 0}
        self._sync_since: float | None = None
        self._sync_wall_s = 0.0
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
        pending = self._syncs.get(source)
        if pending is not None and sim_t >= pending[0] - self.SYNC_TOLERANCE_S:
            del self._syncs[source]  # heard after the sync point was set, from a tick at or after it
            if sim_t <= pending[0] + self.SYNC_TOLERANCE_S:
                self._sync_counts["exact"] += 1

    def sync(self, source: str, sim_t: float, wall_t: float) -> bool:
        """``source`` was just sent the input it ticks on, at ``sim_t``: wait for its tick (see the module doc).

        Returns:
            True if a sync point was set (sync points on, and ``source`` is waited for).
        """
        if self.sync_timeout_s <= 0 or source not in self._progress or not math.isfinite(sim_t):
            return False
        self._syncs[source] = (sim_t, wall_t)
        self._sync_counts["set"] += 1
        return True

    def _sync_pending(self, wall_t: float) -> bool:
        for source, (_t, since) in list(self._syncs.items()):
            if source not in self._progress:
                del self._syncs[source]  # dropped or gone
            elif wall_t - since > self.sync_timeout_s:
                del self._syncs[source]
                self._sync_counts["timeouts"] += 1
        return bool(self._syncs)

    def gone(self, source: str) -> None:
        """``source`` left (its liveliness token went away): stop waiting for it."""
        self._progress.pop(source, None)
        self._syncs.pop(source, None)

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
        syncing = self._sync_pending(wall_t)
        if syncing and self._sync_since is None:
            self._sync_since = wall_t
        elif not syncing and self._sync_since is not None:
            self._sync_wall_s += max(wall_t - self._sync_since, 0.0)
            self._sync_since = None
        if ok:
            if self._stall_since is not None:
                self._stalled_wall_s += max(wall_t - self._stall_since, 0.0)
                self._stall_since = None
        elif self._stall_since is None:
            assert slow is not None
            self._stall_since = wall_t
            self._stalls += 1
            self._by_source[slow[0]] = self._by_source.get(slow[0], 0) + 1
        return ok and not syncing

    @property
    def stalled(self) -> bool:
        """True while the sim waits for the lag (not for a sync point)."""
        return self._stall_since is not None

    @property
    def syncing(self) -> list[str]:
        """The sources whose sync point is pending."""
        return sorted(self._syncs)

    @property
    def sources(self) -> list[str]:
        """The sources currently waited for."""
        return sorted(self._progress)

    def stats(self, wall_t: float) -> GateStats:
        """The statistics so far (an ongoing stall counted up to ``wall_t``)."""
        ongoing = wall_t - self._stall_since if self._stall_since is not None else 0.0
        sync_ongoing = wall_t - self._sync_since if self._sync_since is not None else 0.0
        c = self._sync_counts
        return GateStats(stalls=self._stalls, stalled_wall_s=self._stalled_wall_s + max(ongoing, 0.0),
                         dropped=self._dropped, by_source=dict(sorted(self._by_source.items())),
                         syncs=c["set"], syncs_exact=c["exact"], sync_timeouts=c["timeouts"],
                         sync_wall_s=self._sync_wall_s + max(sync_ongoing, 0.0))


class StartHold:
    """The SITL's side of a START at a fixed sim time: the world stands at the START instant until it has landed.

    A daemon drains zenoh only between its ticks, and with telemetry on the grid it sleeps from one
    position to the next: a START that arrives shortly before a tick is acted on at that tick or at
    the next one, depending on whether the daemon happened to wake in between (live runs began
    0.1 to 0.3 s apart). So once every tug reports WAITING, the world does not step past the next
    START instant (`start_time`) until the START command has been seen and ``settle_s`` of wall time
    has passed (daemons wake every 50 ms of wall time while the clock stands still, and drain their
    samples): every daemon has it before its next tick. Given up after ``wait_s`` without a START
    (a launcher that decided on a later instant, or none: ``tugswarm sitl`` under MAVProxy).

    Args:
        tugs: the tug ids whose WAITING is awaited.
        settle_s: wall seconds between seeing START and stepping on.
        wait_s: wall seconds to wait for a START at the instant.
    """

    def __init__(self, tugs: list[str], settle_s: float = 0.1, wait_s: float = 2.0) -> None:
        self._waiting = dict.fromkeys(tugs, False)
        self.settle_s, self.wait_s = settle_s, wait_s
        self._instant: float | None = None
        self._held_since: float | None = None
        self._start_seen: float | None = None
        self.done = False
        self.outcome = "not reached"
        """``"started"``, ``"no START"`` (given up) or ``"not reached"``."""

    def status(self, tug: str, waiting: bool) -> None:
        """A tug's latest status says WAITING (or not)."""
        if tug in self._waiting:
            self._waiting[tug] = waiting

    def started(self, wall_t: float) -> None:
        """The fleet's START command was seen."""
        if self._start_seen is None:
            self._start_seen = wall_t

    def may_step(self, sim_t: float, wall_t: float) -> bool:
        """True if the world may step from ``sim_t`` now."""
        if self.done:
            return True
        if self._instant is None:
            if self._start_seen is not None:  # a START before the fleet looked ready to us: nothing to align
                self.done, self.outcome = True, "started"
                return True
            if not self._waiting or not all(self._waiting.values()):
                return True
            self._instant = start_time(sim_t)
        if sim_t < self._instant - START_TOLERANCE_S:
            return True
        if self._held_since is None:
            self._held_since = wall_t
        if self._start_seen is not None:
            if wall_t - max(self._start_seen, self._held_since) >= self.settle_s:
                self.done, self.outcome = True, "started"
                return True
            return False
        if wall_t - self._held_since >= self.wait_s:
            self.done, self.outcome = True, "no START"
            return True
        return False
