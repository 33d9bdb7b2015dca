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


# ------------------------------------------------------------------ sync points (deterministic loop delay)

def test_a_sync_point_holds_the_sim_until_that_tug_ticks_at_or_after_it() -> None:
    gate = ProgressGate(max_lag_s=0.3, sync_timeout_s=0.2)
    assert not gate.sync("tug/a", 1.0, wall_t=0.0)  # not waited for yet (no state heard): no sync point
    gate.progress("tug/a", 0.9, 0.0)
    gate.progress("tug/b", 0.9, 0.0)
    assert gate.sync("tug/a", 1.0, wall_t=0.01) and gate.syncing == ["tug/a"]
    assert not gate.may_step(1.0, 0.02)  # well within the lag, but tug/a has not ticked on its position
    gate.progress("tug/a", 0.95, 0.03)  # an older tick's state, heard late: not the answer
    gate.progress("tug/b", 1.0, 0.03)  # another tug's tick does not release tug/a's sync point
    assert not gate.may_step(1.0, 0.04)
    gate.progress("tug/a", 1.0, 0.05)  # its tick at the frozen time
    assert gate.may_step(1.0, 0.06) and gate.syncing == []
    stats = gate.stats(0.1)
    assert (stats.syncs, stats.syncs_exact, stats.sync_timeouts) == (1, 1, 0)
    assert stats.sync_wall_s == pytest.approx(0.04) and stats.stalls == 0  # not counted as a lag stall


def test_a_sync_point_nobody_answers_is_given_up_after_its_timeout() -> None:
    gate = ProgressGate(max_lag_s=0.3, sync_timeout_s=0.2)
    gate.progress("tug/a", 0.9, 0.0)
    gate.sync("tug/a", 1.0, wall_t=0.0)
    assert not gate.may_step(1.0, 0.1)
    assert gate.may_step(1.0, 0.25)  # a tick that published nothing: the fleet goes on
    gate.progress("tug/a", 1.02, 0.3)  # a later answer changes nothing
    gate.progress("tug/b", 1.0, 0.3)
    gate.sync("tug/b", 1.1, 0.3)
    gate.gone("tug/b")  # its daemon went away: no wait for it
    assert gate.may_step(1.1, 0.31)
    stats = gate.stats(0.4)
    assert (stats.syncs, stats.syncs_exact, stats.sync_timeouts) == (2, 0, 1)


def test_sync_points_are_off_by_default_and_a_late_tick_meets_one_but_not_exactly() -> None:
    off = ProgressGate(max_lag_s=0.3)
    off.progress("tug/a", 0.9, 0.0)
    assert not off.sync("tug/a", 1.0, 0.0) and off.may_step(1.0, 0.0)
    gate = ProgressGate(max_lag_s=0.3, sync_timeout_s=0.2)
    gate.progress("tug/a", 0.9, 0.0)
    gate.sync("tug/a", 1.0, 0.0)
    gate.progress("tug/a", 1.004, 0.01)  # read its position after the clock had moved on (a lost race)
    assert gate.may_step(1.0, 0.02)
    assert (gate.stats(0.02).syncs, gate.stats(0.02).syncs_exact) == (1, 0)
    with pytest.raises(ValueError, match="sync_timeout_s"):
        ProgressGate(sync_timeout_s=-1.0)


def test_a_daemon_on_a_clock_frozen_at_each_sync_time_ticks_on_every_position_at_once() -> None:
    """The daemon's own tick scheduler and its core's setpoint rate limiter, fed as the frozen clock feeds them.

    Positions every 0.1 s of sim time (every 10th step of 10 ms), each read at its sync time: the
    scheduler must want to tick at that very time (a clock frozen there cannot reach a later one).
    The same run with the clock frozen exactly on the position grid gets stuck: that is why
    `sync_time` is not the identity.
    """
    from tugswarm.fleet.pacing import sync_time
    from tugswarm.shell import TickScheduler

    def stuck_positions(freeze) -> int:  # noqa: ANN001
        sched = TickScheduler(0.1, fallback_s=0.25)
        next_setpoint = None  # the core's rate limiter (tugswarm.core.node._due)
        stuck = 0
        for k in range(7, 30_000, 10):  # 3000 positions, 300 s of sim time
            t = freeze(k * 0.01)
            sched.position(t)
            if sched.next_tick() > t:
                stuck += 1
                t = sched.next_tick()  # what happens once the clock moves again
            sched.ticked(t)
            due = next_setpoint is None or t >= next_setpoint - 1e-9
            if due:
                nxt = t + 0.1 if next_setpoint is None else next_setpoint + 0.1
                next_setpoint = t + 0.1 if nxt <= t else nxt
            sched.observed(t, approaching=True, setpoint=due)
        return stuck

    assert stuck_positions(sync_time) == 0
    assert stuck_positions(lambda t: t) > 100
    assert sync_time(300.0) - 300.0 < 1e-5  # a few microseconds, far below a 10 ms step


def _demo_sitl_and_a_client():  # noqa: ANN202
    """The demo's SITL world, an endpoint per vehicle on free ports, and a UDP client socket that plays a daemon."""
    from pymavlink.dialects.v20 import ardupilotmega as ml

    from sitl.server import Endpoint
    from sitl.sim import Sim
    from tugswarm.config import load_config

    cfg = load_config(ROOT / "configs" / "demo.toml")
    n = len(cfg.tugs) + 1
    base = free_block(socket.SOCK_DGRAM, n, 10)
    endpoints = [Endpoint(i, f"v{i}", 1 + i, "127.0.0.1", base + 10 * i) for i in range(n)]
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 0))
    return Sim.from_config(cfg), endpoints, client, ml.MAVLink(None, srcSystem=1, srcComponent=191)


def test_the_server_asks_for_sync_points_before_it_sends_positions_and_measures_the_loop() -> None:
    """A client plays a daemon: it answers each position with a setpoint while the gate holds the world."""
    from sitl.loop_delay import LoopDelays, frame_ids
    from sitl.server import Server

    sim, endpoints, client, mav = _demo_sitl_and_a_client()
    client.settimeout(1.0)
    syncs: list[tuple[float, list[int]]] = []
    pending: list[float] = []
    answered: list[float] = []

    def on_positions(sim_t: float, indices: list[int]) -> bool:
        syncs.append((round(sim_t, 6), indices))
        pending.append(sim_t)
        return True

    def gate(sim_t: float) -> bool:  # the world waits until the "daemon" has answered its position
        if not pending:
            return True
        data = client.recv(65535)
        for msg_id, payload in frame_ids(data):
            if msg_id == 33:
                t_pos = pending.pop()
                boot_ms = int.from_bytes(payload[:4], "little")
                sp = mav.set_position_target_global_int_encode(boot_ms, 1, 1, 6, 0b0000_1111_1100_0111, 0, 0, 0,
                                                               0.1, 0.0, 0.0, 0, 0, 0, 0, 0)
                client.sendto(sp.pack(mav), ("127.0.0.1", endpoints[0].port))
                answered.append(t_pos)
        return False  # the answer is read by the next drain, the world still at the position's time

    delays = LoopDelays()
    server = Server(sim, endpoints, speed=0.0, out=io.StringIO(), gate=gate, on_positions=on_positions,
                    sync_head_start_s=0.0, loop_delays=delays)
    client.sendto(mav.heartbeat_encode(18, 8, 0, 0, 0).pack(mav), ("127.0.0.1", endpoints[0].port))  # a client now
    try:
        server.run(duration_s=3.5)
    finally:
        server.close()
        client.close()
    assert len(syncs) >= 3 and all(indices == [0] for _, indices in syncs)  # only the tug with a client
    assert [round(t, 6) for t in answered] == [t for t, _ in syncs][: len(answered)] and len(answered) >= 3
    summary = delays.summary({0: "tug1"})["tug1"]
    # read while the world stood at the position's time, used by the very next autopilot loop
    assert summary["arrival_ms"]["max"] == 0.0
    assert summary["applied_hist_ms"] == {"10": summary["setpoints"]}


def test_streams_requested_at_different_times_leave_at_the_same_sim_instants() -> None:
    """Telemetry due times on a sim-time grid: whenever a daemon asked, its positions share the others' instants."""
    from sitl.params import ParamTable
    from sitl.streams import StreamScheduler

    names = frozenset({"GLOBAL_POSITION_INT", "ATTITUDE", "GPS_RAW_INT", "HEARTBEAT"})
    sent: dict[float, list[tuple[str, float]]] = {}
    for asked_at in (0.37, 1.13, 2.91):
        sched = StreamScheduler(ParamTable(), names)
        requested = False
        for k in range(1, 500, 2):  # polls after each 50 Hz autopilot loop of 10 ms steps: t = 0.01, 0.03, ...
            t = k * 0.01
            if not requested and t >= asked_at:
                sched.set_interval("GLOBAL_POSITION_INT", 0.1)
                sched.set_interval("ATTITUDE", 0.1)
                sched.set_interval("GPS_RAW_INT", 0.2)
                requested = True
            sent[asked_at] = sent.get(asked_at, []) + [(n, round(t, 6)) for n in sched.due(t) if requested]
    after = {a: [(n, t) for n, t in s if t > 3.0] for a, s in sent.items()}
    assert after[0.37] == after[1.13] == after[2.91] and after[0.37]
    positions = [t for n, t in after[0.37] if n == "GLOBAL_POSITION_INT"]
    assert positions == [round(3.01 + 0.1 * i, 6) for i in range(len(positions))]  # the poll after each 0.1 s
    attitudes = [t for n, t in after[0.37] if n == "ATTITUDE"]
    assert attitudes == positions  # in the same datagram as the position: read at the same frozen instant


def test_start_goes_out_at_a_fixed_sim_time_halfway_between_telemetry_instants() -> None:
    from tugswarm.fleet.pacing import START_NOT_BEFORE_S, start_time

    # a fleet ready at 1.7 s (real time) or at 4.9 s (a slow start) starts at the same instant
    assert start_time(1.7) == start_time(4.9) == pytest.approx(START_NOT_BEFORE_S + 0.06)
    assert start_time(5.06) == pytest.approx(5.06)
    assert start_time(5.07) == pytest.approx(6.06)  # ready later: the next whole second
    assert start_time(12.5) == pytest.approx(13.06)
    for ready in (0.0, 3.3, 7.77, 20.01):
        t = start_time(ready)
        assert t >= ready and abs((t - 0.01) % 0.1 - 0.05) < 1e-9  # 50 ms from the positions polled at .x1


def test_a_held_server_does_not_step_before_every_endpoint_has_a_client() -> None:
    from sitl.server import Server

    sim, endpoints, client, mav = _demo_sitl_and_a_client()
    pauses: list[tuple[float, float]] = []

    server = Server(sim, endpoints, speed=0.0, out=io.StringIO(), on_pause=lambda t, v: pauses.append((t, v)),
                    hold_for_clients=True, pause_repeat_s=0.0)
    try:
        client.sendto(mav.heartbeat_encode(18, 8, 0, 0, 0).pack(mav), ("127.0.0.1", endpoints[0].port))
        import threading  # the other clients connect while the server runs (holds)

        def connect_rest() -> None:
            import time

            time.sleep(0.3)
            for ep in endpoints[1:]:
                client.sendto(mav.heartbeat_encode(18, 8, 0, 0, 0).pack(mav), ("127.0.0.1", ep.port))

        threading.Thread(target=connect_rest, daemon=True).start()
        server.run(duration_s=0.2)
    finally:
        server.close()
        client.close()
    assert sim.t == pytest.approx(0.2)
    held = [p for p in pauses if p[1] == 0.0]
    assert held and all(t == 0.0 for t, _ in held)  # held at time zero, announced as a pause
    assert pauses[-1] == (0.0, server.speed)  # the resumption, then it ran
    assert server.paused_wall_s >= 0.25  # it waited for the clients that came 0.3 s later


def test_the_world_stands_at_the_start_instant_until_start_has_landed() -> None:
    from tugswarm.fleet.pacing import StartHold

    hold = StartHold(["a", "b"], settle_s=0.1, wait_s=2.0)
    assert hold.may_step(0.3, wall_t=0.0)  # nobody ready yet
    hold.status("a", True)
    assert hold.may_step(0.31, 0.0)
    hold.status("b", True)  # the fleet is ready at 0.32 s: START belongs at 5.06 s
    assert hold.may_step(0.32, 0.0) and hold.may_step(5.05, 1.0)
    assert not hold.may_step(5.06, 1.0)  # stands at the instant
    assert not hold.may_step(5.06, 1.5)
    hold.started(wall_t=1.6)  # the launcher's START, sent on the frozen clock
    assert not hold.may_step(5.06, 1.65)  # the daemons drain it meanwhile
    assert hold.may_step(5.06, 1.71) and hold.outcome == "started"
    assert hold.may_step(6.06, 9.0)  # once only

    lost = StartHold(["a"], settle_s=0.1, wait_s=2.0)
    lost.status("a", True)
    assert lost.may_step(4.0, 0.0) and not lost.may_step(5.06, 0.0)
    assert lost.may_step(5.06, 2.01) and lost.outcome == "no START"  # no launcher (or a later instant)
