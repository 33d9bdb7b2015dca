"""Pieces the fleet's shells share (tug daemon, barge bridge, operator): tick scheduling, signals, clocks, zenoh.

Impure helpers for `tugswarm.daemon`, `tugswarm.barge_bridge` and `tugswarm.operator`; the
`TickScheduler` itself is pure (times are passed in) and unit-tested against the core's rate limiter.
"""

from __future__ import annotations

import math
import signal
import time

import zenoh

from tugswarm.codec import payloads
from tugswarm.transport.clock import FLEET_MAX_AHEAD_S, Clock, MonotonicClock, SimClockFollower
from tugswarm.transport.zenoh_bus import RadioModel, ZenohBus, make_zenoh_config
from tugswarm.zenoh_plan import SessionPlan

__all__ = ["TickScheduler", "StopFlag", "WallClock", "CLOCKS", "open_bus", "make_clock", "wait_sim_clock", "wall_delay"]


class TickScheduler:
    """When the daemon ticks its core: right after each new own position. Pure; times on the daemon's clock.

    The lowest position-to-setpoint latency comes from ticking as soon as a position arrives. The
    core, though, emits a setpoint only on a tick at or after its next due time ``N`` (its rate
    limiter: ``N`` advances by one control period per setpoint, and re-anchors to ``t + period``
    after a tick more than a period late). The scheduler mirrors ``N`` from the setpoints it sees
    and, for a position arriving at ``a`` while the tug approaches:

    - ``a >= N`` (or ``N`` unknown): tick now;
    - ``a`` early by at most ``hold_s`` (arrival jitter): tick at ``N``, so this position still makes
      this period's setpoint;
    - earlier than that (the position stream is out of phase with ``N``): skip it. The next position,
      one period later, is then past ``N``; from there on every position is (the core's grid runs a
      little behind the arrivals), at the cost of one setpoint.

    Outside the approach it ticks on every position. Without positions a fallback timer ticks every
    ``fallback_s`` (longer than the position period, so it never steals a setpoint from a position):
    staleness is still noticed and heartbeats still go out. A mirror that turns out wrong (a tick
    past ``N`` without a setpoint) is forgotten and relearnt from the next setpoint.

    Args:
        period_s: the control period [s].
        fallback_s: the longest time between ticks [s].
        hold_s: the longest a position is held for its setpoint [s].
    """

    def __init__(self, period_s: float, fallback_s: float, hold_s: float = 0.003) -> None:
        if not (period_s > 0 and fallback_s > period_s and 0 <= hold_s < period_s):
            raise ValueError(f"period_s, fallback_s, hold_s: need 0 <= hold < period < fallback, got "
                             f"{period_s!r}, {fallback_s!r}, {hold_s!r}")
        self.period_s, self.fallback_s, self.hold_s = period_s, fallback_s, hold_s
        self.due: float | None = None
        """The mirrored next due time ``N`` of the core's setpoints (None: unknown)."""
        self.approaching = False
        self.skipped = 0
        """Positions skipped to re-phase (see the class doc)."""
        self._last_tick = -math.inf
        self._position_t: float | None = None

    def position(self, t: float) -> None:
        """A new own position arrived at ``t``."""
        if self._position_t is not None:
            return  # an older one is still waiting: it ticks for both
        if self.approaching and self.due is not None and self.due - t > self.hold_s:
            self.skipped += 1  # out of phase: the next position will be due
            return
        self._position_t = t

    def observed(self, t: float, approaching: bool, setpoint: bool) -> None:
        """After the tick at ``t``: is the core approaching, and did it emit a setpoint?"""
        self.approaching = approaching
        if not approaching:
            return
        if setpoint:
            n = self.due
            self.due = n + self.period_s if n is not None and n + self.period_s > t else t + self.period_s
        elif self.due is not None and t >= self.due - 1e-9:
            self.due = None  # it was due by our mirror but nothing came: relearn

    def next_tick(self) -> float:
        """When to tick next (may be in the past: tick now)."""
        timer = self._last_tick + self.fallback_s
        if self._position_t is None:
            return timer
        if self.approaching and self.due is not None and self._position_t < self.due:
            return min(self.due, timer)
        return self._position_t

    def ticked(self, t: float) -> None:
        """A tick happened at ``t``."""
        self._last_tick = t
        self._position_t = None


class StopFlag:
    """SIGINT/SIGTERM -> a flag the loop polls (the handler does nothing else). A second signal forces."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.forced = False

    def install(self) -> None:
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._on_signal)

    def _on_signal(self, signum: int, frame: object) -> None:
        del frame
        if self.signum is not None:
            self.forced = True
        self.signum = signum

    def __bool__(self) -> bool:
        return self.signum is not None


def open_bus(p: SessionPlan, stop: StopFlag, *, clock: Clock | None = None, radio: RadioModel | None = None,
             retry_s: float = 30.0) -> ZenohBus:
    """A `ZenohBus` for a plan; a client whose router is not up yet retries (stop-aware) for ``retry_s``.

    Raises:
        zenoh.ZError: still failing after ``retry_s``, or a listen port in use.
        KeyboardInterrupt: never; returns what it has if ``stop`` is raised (the caller checks).
    """
    config = make_zenoh_config(p.mode, p.listen, p.connect, p.lease_ms)
    deadline = time.monotonic() + retry_s
    while True:
        try:
            return ZenohBus(zenoh.open(config), clock=clock, radio=radio)
        except zenoh.ZError:
            if p.mode != "client" or time.monotonic() >= deadline or stop:
                raise
            time.sleep(0.2)
            config = make_zenoh_config(p.mode, p.listen, p.connect, p.lease_ms)  # a Config is consumed by open


class WallClock:
    """UNIX time (``time.time()``): the fleet time of boats on different machines, NTP/PTP/GPS-synced.

    Monotonic clocks of two computers are unrelated, and the core compares its own time with the
    stamps in the neighbours' and the barge's messages (staleness, future stamps), so a fleet spread
    over several computers needs a shared clock. Keep it slewed (chrony), not stepped: a step back
    makes the core refuse ticks ("tick:backwards") until time catches up.
    """

    def now(self) -> float:
        return time.time()

    def sleep_until(self, t: float) -> None:
        delay = t - time.time()
        if delay > 0:
            time.sleep(delay)


CLOCKS = ("monotonic", "sim", "wall")


def make_clock(kind: str) -> Clock:
    """``monotonic``, ``wall`` or ``sim`` (a `SimClockFollower`: feed it with ``subscribe`` on a session)."""
    if kind == "monotonic":
        return MonotonicClock()
    if kind == "wall":
        return WallClock()
    if kind == "sim":
        return SimClockFollower(holdover_s=1.0, max_ahead_s=FLEET_MAX_AHEAD_S)
    raise ValueError(f"clock: must be one of {', '.join(CLOCKS)}, got {kind!r}")


def wait_sim_clock(clock: Clock, bus: ZenohBus, fleet: str, stop: StopFlag, timeout_s: float) -> bool:
    """Subscribe a `SimClockFollower` to the fleet's clock and wait (stop-aware) for the first message."""
    if not isinstance(clock, SimClockFollower):
        return True
    clock.subscribe(bus.session, payloads.clock_key(fleet))
    deadline = time.monotonic() + timeout_s
    while not stop and time.monotonic() < deadline:
        if clock.wait_ready(0.2):
            return True
    return clock.ready


def wall_delay(clock: Clock, sim_delay_s: float) -> float:
    """Wall seconds until ``sim_delay_s`` of the clock's time has passed (bounded: 50 ms if paused)."""
    if isinstance(clock, SimClockFollower):
        speed = clock.speed_factor() if clock.ready else 0.0
        return 0.05 if speed <= 0 else sim_delay_s / speed
    return sim_delay_s
