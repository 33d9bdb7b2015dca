"""Clocks for the shell: one tiny interface, ``now() -> float`` [s] and ``sleep_until(t)``.

- `MonotonicClock`: ``time.monotonic()``; shared by every process on one machine (CLOCK_MONOTONIC),
  so stamps from different daemons on the same host are comparable.
- `SimClockFollower`: the fleet's sim time (like ROS ``use_sim_time``). It reads `SimClock`
  messages from the ``tugswarm/<fleet>/clock`` topic and extrapolates between them with the
  published speed factor, so a daemon can tick at 10 Hz of *sim* time while the SITL publishes the
  clock at a lower rate. ``now()`` never goes backwards; after ``holdover_s`` of wall time without a
  clock message it stops advancing (a dead simulator freezes time rather than letting it run on).
  With ``max_ahead_s`` it also never runs more than that many *sim* seconds past the last message:
  a simulator that is held (a fleet's conservative time sync, `tugswarm.fleet.pacing`) or slower
  than it announced is then not overtaken by its followers, whatever the wall clock does.

The core never sees a clock: the shell calls ``now()`` and passes ``t`` in.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

from tugswarm.codec import payloads
from tugswarm.codec.errors import DecodeError
from tugswarm.core.messages import SimClock

__all__ = ["Clock", "MonotonicClock", "SimClockFollower", "ClockNotReady", "FLEET_MAX_AHEAD_S"]

FLEET_MAX_AHEAD_S = 0.25
"""`SimClockFollower.max_ahead_s` for a fleet's processes (the SITL node publishes >= 10 clocks per sim s)."""


class Clock(Protocol):
    """What the shell needs from a clock."""

    def now(self) -> float:
        """Current time [s]."""
        ...

    def sleep_until(self, t: float) -> None:
        """Block until ``now() >= t`` (returns at once if it already is)."""
        ...


class ClockNotReady(RuntimeError):
    """`SimClockFollower.now` before the first clock message."""


class MonotonicClock:
    """Wall-clock seconds from ``time.monotonic()``."""

    def now(self) -> float:
        """``time.monotonic()`` [s]."""
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        """Sleep until monotonic time ``t`` [s]."""
        delay = t - time.monotonic()
        if delay > 0:
            time.sleep(delay)


class SimClockFollower:
    """Sim time from `SimClock` messages, extrapolated in between.

    Thread-safe: `feed` may be called from a zenoh callback thread while the loop calls `now`.

    Args:
        holdover_s: wall seconds after the last message during which time is extrapolated; after
            that it stands still until the next message.
        max_ahead_s: sim seconds past the last message beyond which time stands still (None: only
            the holdover bounds it). A fleet's SITL publishes at least 10 clock messages per sim
            second, so 0.25 s tolerates one late message without a stand-still.
        wall: the wall clock used for extrapolation (injectable for tests).
    """

    def __init__(self, *, holdover_s: float = 1.0, max_ahead_s: float | None = None,
                 wall: Callable[[], float] = time.monotonic) -> None:
        if not holdover_s > 0:
            raise ValueError(f"holdover_s: must be > 0, got {holdover_s!r}")
        if max_ahead_s is not None and not max_ahead_s > 0:
            raise ValueError(f"max_ahead_s: must be > 0 or None, got {max_ahead_s!r}")
        self.holdover_s = holdover_s
        self.max_ahead_s = max_ahead_s
        self._wall = wall
        self._cond = threading.Condition()
        self._base: tuple[float, float, float] | None = None  # (sim time, wall time, speed)
        self._last_out = float("-inf")
        self._subscriber: Any = None
        self.rejected = 0
        """Clock payloads that did not decode, or went backwards."""

    # ------------------------------------------------------------ input

    def feed(self, msg: SimClock, wall_t: float | None = None) -> None:
        """Take one clock message received at wall time ``wall_t`` (default: now)."""
        wall_t = self._wall() if wall_t is None else wall_t
        with self._cond:
            if self._base is not None and msg.sim_time_s < self._base[0]:
                self.rejected += 1  # out of order (or a restarted simulator: make a new follower)
                return
            self._base = (msg.sim_time_s, wall_t, msg.speed_factor)
            self._cond.notify_all()

    def feed_payload(self, data: bytes, wall_t: float | None = None) -> bool:
        """Decode a ``sim-clock`` payload and `feed` it; False (and counted) if it does not decode."""
        try:
            msg = payloads.decode("sim-clock", data)
        except DecodeError:
            with self._cond:
                self.rejected += 1
            return False
        assert isinstance(msg, SimClock)
        self.feed(msg, wall_t)
        return True

    def subscribe(self, session: Any, key: str) -> Any:
        """Follow ``key`` on an open zenoh session; the subscriber lives until the session closes.

        The callback runs on zenoh's receive thread (``indirect=False``): it only decodes 21 bytes
        and takes a lock, and a direct callback does not create the non-daemon Python thread that
        can hang interpreter exit (zenoh reference §1 "Exit hang").
        """
        import zenoh  # the transport layer's import; kept local so the clock is usable without it

        def on_sample(sample: Any) -> None:
            self.feed_payload(sample.payload.to_bytes())

        self._subscriber = session.declare_subscriber(key, zenoh.handlers.Callback(on_sample, indirect=False))
        return self._subscriber

    # ------------------------------------------------------------ Clock

    @property
    def ready(self) -> bool:
        """True once a clock message has arrived."""
        with self._cond:
            return self._base is not None

    def wait_ready(self, timeout_s: float) -> bool:
        """Block until the first clock message, at most ``timeout_s`` wall seconds."""
        with self._cond:
            return self._cond.wait_for(lambda: self._base is not None, timeout=timeout_s)

    def speed_factor(self) -> float:
        """The last announced speed factor (sim seconds per wall second)."""
        with self._cond:
            if self._base is None:
                raise ClockNotReady("no sim clock message yet")
            return self._base[2]

    def _now_locked(self) -> float:
        if self._base is None:
            raise ClockNotReady("no sim clock message yet")
        sim, wall, speed = self._base
        elapsed = min(max(self._wall() - wall, 0.0), self.holdover_s)
        ahead = speed * elapsed
        if self.max_ahead_s is not None and ahead > self.max_ahead_s:
            ahead = self.max_ahead_s
        out = max(sim + ahead, self._last_out)  # never backwards
        self._last_out = out
        return out

    def now(self) -> float:
        """Sim time [s].

        Raises:
            ClockNotReady: no clock message yet (use `wait_ready`).
        """
        with self._cond:
            return self._now_locked()

    def sleep_until(self, t: float, *, max_step_s: float = 0.05) -> None:
        """Block until sim time ``t`` [s]; wakes on every clock message, so pauses and speed changes apply.

        Raises:
            ClockNotReady: no clock message yet.
        """
        with self._cond:
            while True:
                now = self._now_locked()
                if now >= t:
                    return
                speed = self._base[2] if self._base is not None else 0.0
                wait = max_step_s if speed <= 0 else min(max_step_s, (t - now) / speed)
                self._cond.wait(timeout=max(wait, 1e-4))
