"""Clocks: monotonic, and the sim-clock follower driven by an injected wall clock (no sleeping on sim time)."""

from __future__ import annotations

import threading
import time

import pytest

from tugswarm.codec import payloads
from tugswarm.core.messages import SimClock
from tugswarm.transport.clock import ClockNotReady, MonotonicClock, SimClockFollower


class Wall:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_monotonic_clock_sleeps_until() -> None:
    c = MonotonicClock()
    target = c.now() + 0.02
    c.sleep_until(target)
    assert c.now() >= target
    c.sleep_until(0.0)  # in the past: returns at once


def test_follower_extrapolates_with_the_speed_factor() -> None:
    wall = Wall()
    f = SimClockFollower(wall=wall, holdover_s=2.0)
    with pytest.raises(ClockNotReady):
        f.now()
    f.feed(SimClock(seq=0, sim_time_s=10.0, speed_factor=4.0))
    assert f.ready and f.now() == 10.0
    wall.t += 0.25
    assert f.now() == pytest.approx(11.0)
    wall.t += 10.0  # no message for longer than the holdover: time stands at 10 + 4 * 2
    assert f.now() == pytest.approx(18.0)


def test_follower_never_goes_backwards_and_drops_stale_messages() -> None:
    wall = Wall()
    f = SimClockFollower(wall=wall)
    f.feed(SimClock(seq=0, sim_time_s=10.0, speed_factor=2.0))
    wall.t += 0.5
    assert f.now() == pytest.approx(11.0)
    f.feed(SimClock(seq=1, sim_time_s=10.8, speed_factor=2.0))  # the sim ran slower than announced
    assert f.now() == pytest.approx(11.0)  # held, not rewound
    wall.t += 0.2
    assert f.now() == pytest.approx(11.2)
    f.feed(SimClock(seq=0, sim_time_s=5.0, speed_factor=1.0))  # out of order
    assert f.rejected == 1 and f.speed_factor() == 2.0


def test_follower_pause_and_payloads() -> None:
    wall = Wall()
    f = SimClockFollower(wall=wall)
    assert f.feed_payload(payloads.encode(SimClock(seq=0, sim_time_s=3.0, speed_factor=0.0)))
    wall.t += 5.0
    assert f.now() == 3.0  # paused
    assert not f.feed_payload(b"\x01garbage")
    assert f.rejected == 1


def test_sleep_until_wakes_on_clock_messages() -> None:
    f = SimClockFollower(holdover_s=5.0)
    f.feed(SimClock(seq=0, sim_time_s=0.0, speed_factor=0.0))  # paused: sleeping needs a message to end
    done = threading.Event()

    def sleeper() -> None:
        f.sleep_until(50.0)
        done.set()

    thread = threading.Thread(target=sleeper)
    thread.start()
    time.sleep(0.05)
    assert not done.is_set()
    f.feed(SimClock(seq=1, sim_time_s=50.0, speed_factor=1.0))
    assert done.wait(1.0)
    thread.join()
