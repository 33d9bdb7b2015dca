"""Conservative time sync: the gate (pure), the sim-clock follower's cap, the SITL server held by a gate."""

from __future__ import annotations

import io
import socket
from pathlib import Path

import pytest

from tests.ports import free_block

from tugswarm.core.messages import SimClock
from tugswarm.fleet.pacing import ProgressGate
from tugswarm.transport.clock import SimClockFollower

ROOT = Path(__file__).resolve().parents[2]


def test_the_sim_waits_for_the_slowest_source_within_the_lag() -> None:
    gate = ProgressGate(max_lag_s=0.3, drop_after_s=1.0)
    assert gate.may_step(5.0, wall_t=0.0)  # nobody to wait for yet
    gate.progress("tug/a", 5.0, wall_t=0.0)
    gate.progress("tug/b", 4.8, wall_t=0.0)
    assert gate.slowest(0.0) == ("tug/b", 4.8)
    assert gate.may_step(5.1, 0.01)  # 0.3 s past the slowest
    assert not gate.may_step(5.11, 0.02) and gate.stalled
    assert not gate.may_step(5.11, 0.05)  # still the same wait
    gate.progress("tug/b", 5.0, wall_t=0.06)
    assert gate.may_step(5.11, 0.07) and not gate.stalled
    stats = gate.stats(0.1)
    assert stats.stalls == 1 and stats.stalled_wall_s == pytest.approx(0.05) and stats.by_source == {"tug/b": 1}


def test_progress_never_goes_back_and_slow_streams_do_not_join() -> None:
    gate = ProgressGate(max_lag_s=0.3)
    gate.progress("tug/a", 2.0, 0.0, join=False)  # a 1 Hz status before the first state: not waited for
    assert gate.sources == []
    gate.progress("tug/a", 2.0, 0.0)
    gate.progress("tug/a", 1.0, 0.1)  # reordered delivery
    gate.progress("tug/a", float("nan"), 0.1)
    assert gate.slowest(0.1) == ("tug/a", 2.0)
    gate.progress("tug/a", 2.5, 0.2, join=False)  # a joined source's status counts
    assert gate.slowest(0.2) == ("tug/a", 2.5)


def test_a_silent_or_departed_source_is_dropped_so_a_dead_daemon_cannot_stop_the_sim() -> None:
    gate = ProgressGate(max_lag_s=0.3, drop_after_s=1.0)
    gate.progress("tug/a", 1.0, wall_t=10.0)
    gate.progress("barge", 1.0, wall_t=10.0)
    assert not gate.may_step(2.0, 10.5)
    gate.gone("barge")
    assert not gate.may_step(2.0, 10.9)  # tug/a heard 0.9 s ago: still waited for
    assert gate.may_step(2.0, 11.1)  # silent for more than 1 s of wall time
    assert gate.sources == [] and gate.stats(11.1).dropped == 1
    gate.progress("tug/a", 2.0, wall_t=12.0)  # back (a restarted daemon): waited for again
    assert gate.sources == ["tug/a"]


def test_bad_parameters_are_named() -> None:
    with pytest.raises(ValueError, match="max_lag_s"):
        ProgressGate(max_lag_s=0.0)
    with pytest.raises(ValueError, match="drop_after_s"):
        ProgressGate(drop_after_s=-1.0)
    with pytest.raises(ValueError, match="max_ahead_s"):
        SimClockFollower(max_ahead_s=0.0)


class _Wall:
    def __init__(self) -> None:
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


def test_a_capped_follower_never_runs_far_past_a_held_simulator() -> None:
    wall = _Wall()
    f = SimClockFollower(holdover_s=1.0, max_ahead_s=0.25, wall=wall)
    f.feed(SimClock(seq=1, sim_time_s=10.0, speed_factor=5.0))
    wall.t += 0.04
    assert f.now() == pytest.approx(10.2)
    wall.t += 0.5  # no message (the SITL is held): 10 + 5 * 0.54 uncapped; capped at 10.25
    assert f.now() == pytest.approx(10.25)
    f.feed(SimClock(seq=2, sim_time_s=10.1, speed_factor=0.0))  # the pause announcement
    wall.t += 1.0
    assert f.now() == pytest.approx(10.25)  # never backwards, and not forward while paused
    f.feed(SimClock(seq=3, sim_time_s=10.3, speed_factor=5.0))
    wall.t += 0.01
    assert f.now() == pytest.approx(10.35)
    uncapped = SimClockFollower(holdover_s=1.0, wall=wall)
    uncapped.feed(SimClock(seq=1, sim_time_s=10.0, speed_factor=5.0))
    wall.t += 0.5
    assert uncapped.now() == pytest.approx(12.5)  # the old contract without the cap


def test_the_server_holds_the_world_while_the_gate_is_closed_and_announces_pause_and_resume() -> None:
    from sitl.server import Endpoint, Server
    from sitl.sim import Sim
    from tugswarm.config import load_config

    cfg = load_config(ROOT / "configs" / "demo.toml")
    sim = Sim.from_config(cfg)
    base = free_block(socket.SOCK_DGRAM, len(cfg.tugs) + 1, 10)
    endpoints = [Endpoint(i, f"v{i}", 1 + i, "127.0.0.1", base + 10 * i) for i in range(len(cfg.tugs) + 1)]
    asked: list[float] = []
    pauses: list[tuple[float, float]] = []

    def gate(sim_t: float) -> bool:  # closed for 20 asks at t = 0.1 s, open otherwise
        asked.append(sim_t)
        return not (abs(sim_t - 0.1) < 1e-9 and sum(abs(a - 0.1) < 1e-9 for a in asked) <= 20)

    server = Server(sim, endpoints, speed=0.0, out=io.StringIO(), gate=gate,
                    on_pause=lambda t, speed: pauses.append((round(t, 6), speed)), pause_repeat_s=10.0)
    try:
        server.run(duration_s=0.3)
    finally:
        server.close()
    assert sim.t == pytest.approx(0.3)
    assert sum(abs(a - 0.1) < 1e-9 for a in asked) == 21  # held at 0.1 s, stepped on the 21st ask
    assert pauses == [(0.1, 0.0), (0.1, 0.0)]  # paused, resumed with the server's speed (0: unpaced)
    assert server.paused_wall_s > 0.0
