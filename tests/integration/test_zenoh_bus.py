"""ZenohBus on real zenoh sessions over 127.0.0.1 (multicast off, a free port per test).

Every session is opened in a fixture or a ``with`` block, so a failing test cannot leave one open
(an unclosed session can hang pytest at exit).
"""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

from tugswarm.codec import payloads
from tugswarm.core.messages import Phase, SimClock, TugState
from tugswarm.transport.clock import SimClockFollower
from tugswarm.transport.zenoh_bus import (
    RadioEmulator,
    RadioModel,
    Received,
    ZenohBus,
    make_zenoh_config,
)

pytestmark = pytest.mark.integration

FLEET = "t"


def _state(tug_id: str, seq: int = 0) -> bytes:
    return payloads.encode(TugState(tug_id=tug_id, seq=seq, t=1.0, x_m=1.0, y_m=2.0, vx_mps=0.0, vy_mps=0.0,
                                    cov_xx_m2=1.0, cov_xy_m2=0.0, cov_yy_m2=1.0, yaw_rad=0.0, phase=Phase.WAITING,
                                    attached=False))


def _poll_until(bus: ZenohBus, want: Callable[[list[Received]], bool], timeout_s: float = 5.0) -> list[Received]:
    got: list[Received] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got.extend(bus.poll())
        if want(got):
            return got
        time.sleep(0.01)
    raise AssertionError(f"timed out with {len(got)} samples ({sum(s.key.endswith('/cmd') for s in got)} on /cmd; bus received {bus.received}, "
                         f"radio in flight {bus.radio.in_flight if bus.radio is not None else None})")


@pytest.fixture
def buses() -> Iterator[Callable[..., ZenohBus]]:
    opened: list[ZenohBus] = []

    def make(*args, **kwargs) -> ZenohBus:
        bus = ZenohBus.open(*args, **kwargs)
        opened.append(bus)
        return bus

    yield make
    for bus in opened:
        bus.close()


@pytest.fixture
def children() -> Iterator[Callable[..., subprocess.Popen[str]]]:
    procs: list[subprocess.Popen[str]] = []

    def spawn(code: str, *args: str) -> subprocess.Popen[str]:
        proc = subprocess.Popen([sys.executable, "-c", code, *args], stdout=subprocess.PIPE, text=True)
        procs.append(proc)
        assert proc.stdout is not None and proc.stdout.readline().strip() == "READY"
        return proc

    yield spawn
    for proc in procs:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGCONT)
            proc.kill()
        proc.wait(timeout=5)


# ------------------------------------------------------------------ config


def test_config_is_hermetic_and_needs_endpoints() -> None:
    c = make_zenoh_config("peer", listen=["tcp/127.0.0.1:7447"], lease_ms=800)
    assert json.loads(c.get_json("scouting/multicast/enabled")) is False
    assert json.loads(c.get_json("transport/link/tx/lease")) == 800
    assert json.loads(c.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    for kwargs, key in [({}, "listen, connect"), ({"mode": "client", "listen": ["tcp/127.0.0.1:1"]}, "connect"),
                        ({"mode": "router", "connect": ["tcp/127.0.0.1:1"]}, "listen"),
                        ({"mode": "mesh", "listen": ["tcp/127.0.0.1:1"]}, "mode"),
                        ({"listen": ["127.0.0.1:7447"]}, "listen"),
                        ({"listen": ["tcp/127.0.0.1:1"], "lease_ms": 50}, "lease_ms")]:
        with pytest.raises(ValueError, match=key):
            make_zenoh_config(**kwargs)


# ------------------------------------------------------------------ pub/sub


def test_pub_sub_round_trip_between_peers(buses, zenoh_endpoint) -> None:
    ep = zenoh_endpoint()
    a = buses("peer", listen=[ep])
    b = buses("peer", connect=[ep])
    b.subscribe(payloads.tug_key_pattern(FLEET))
    key = payloads.tug_state_key(FLEET, "tug1")
    pub = a.declare_publisher(key, "tug-state")
    deadline = time.monotonic() + 5
    while not pub.matching_status.matching and time.monotonic() < deadline:
        time.sleep(0.01)
    # Only now: a's own subscriber would make the publisher "match" before b's subscription arrived.
    a.subscribe(payloads.tug_key_pattern(FLEET))  # remote only: a must not get its own puts
    for seq in range(5):
        a.put(key, _state("tug1", seq), "tug-state")
    got = _poll_until(b, lambda g: len(g) == 5)
    assert [payloads.decode("tug-state", s.payload).seq for s in got] == [0, 1, 2, 3, 4]
    assert {s.key for s in got} == {key}
    assert all(isinstance(s.t, float) for s in got)
    assert a.poll() == []


def test_encoding_names_reach_the_subscriber(buses, zenoh_endpoint) -> None:
    ep = zenoh_endpoint()
    a = buses("peer", listen=[ep])
    b = buses("peer", connect=[ep])
    sub = b.session.declare_subscriber("tugswarm/t/clock", zenoh.handlers.RingChannel(4))
    try:
        pub = a.declare_publisher("tugswarm/t/clock", "sim-clock")
        while not pub.matching_status.matching:
            time.sleep(0.01)
        pub.put(payloads.encode(SimClock(seq=0, sim_time_s=1.0, speed_factor=1.0)))
        sample = None
        deadline = time.monotonic() + 5
        while sample is None and time.monotonic() < deadline:
            sample = sub.try_recv()
            time.sleep(0.01)
        assert sample is not None and str(sample.encoding) == "application/x-tugswarm-sim-clock;v1"
    finally:
        sub.undeclare()


# ------------------------------------------------------------------ liveliness

CHILD = r"""
import sys, time
from tugswarm.transport.zenoh_bus import ZenohBus
with ZenohBus.open("peer", connect=[sys.argv[1]], lease_ms=int(sys.argv[3]) if len(sys.argv) > 3 else 1000) as bus:
    bus.declare_token(sys.argv[2])
    print("READY", flush=True)
    while True:
        time.sleep(0.1)
"""


def _presence_until(bus: ZenohBus, alive: bool, timeout_s: float) -> float:
    start = time.monotonic()
    while time.monotonic() - start < timeout_s:
        for p in bus.poll_presence():
            if p.alive is alive:
                return time.monotonic() - start
        time.sleep(0.005)
    raise AssertionError(f"no presence alive={alive} within {timeout_s} s")


def test_liveliness_delete_on_sigkill_comes_from_the_closed_link_not_the_lease(buses, children, zenoh_endpoint) -> None:
    # the child's lease is 20 s, so a delete well inside it can only come from the closed connection (a
    # wall-clock bound of a second flaked on a loaded machine; this keeps the behaviour, not the timing)
    ep = zenoh_endpoint()
    me = buses("peer", listen=[ep])
    me.declare_token(payloads.alive_key(FLEET, "tug", "me"))
    me.watch(payloads.alive_pattern(FLEET))
    child = children(CHILD, ep, payloads.alive_key(FLEET, "tug", "child"), "20000")
    _presence_until(me, True, 5.0)
    child.kill()
    assert _presence_until(me, False, 10.0) < 10.0
    assert me.poll_presence() == []  # our own token never shows up


def test_liveliness_delete_of_a_frozen_process_after_the_lease(buses, children, zenoh_endpoint) -> None:
    ep = zenoh_endpoint()
    me = buses("peer", listen=[ep])
    me.watch(payloads.alive_pattern(FLEET, "tug"))
    child = children(CHILD, ep, payloads.alive_key(FLEET, "tug", "frozen"))
    _presence_until(me, True, 5.0)
    os.kill(child.pid, signal.SIGSTOP)  # sockets stay open: only the lease (1 s) can tell; a frozen process
    assert _presence_until(me, False, 8.0) < 8.0  # would otherwise be listed alive for ever


# ------------------------------------------------------------------ radio emulation


def test_radio_emulator_is_deterministic_and_delays() -> None:
    model = RadioModel(loss=0.3, latency_s=0.3, jitter_s=0.1, seed=7)
    runs = []
    for _ in range(2):
        radio = RadioEmulator(model)
        for i in range(1000):
            radio.admit(Received(i * 0.01, "k", struct.pack("<I", i)))
        assert radio.release(0.29) == []
        out = radio.release(100.0)
        runs.append([struct.unpack("<I", s.payload)[0] for s in out])
        delays = [s.t - struct.unpack("<I", s.payload)[0] * 0.01 for s in out]
        assert all(0.3 - 1e-9 <= d <= 0.4 + 1e-9 for d in delays)
        assert [s.t for s in out] == sorted(s.t for s in out)
    assert runs[0] == runs[1]
    assert 0.3 - 0.05 < 1 - len(runs[0]) / 1000 < 0.3 + 0.05


def test_radio_loss_and_latency_on_a_real_subscription(buses, zenoh_endpoint) -> None:
    ep = zenoh_endpoint()
    a = buses("peer", listen=[ep])
    b = buses("peer", connect=[ep], radio=RadioModel(loss=0.2, latency_s=0.3, seed=3))
    b.subscribe(payloads.tug_key_pattern(FLEET), capacity=4096, radio=True)
    b.subscribe(payloads.cmd_key(FLEET))  # not through the radio
    pub = a.declare_publisher(payloads.tug_state_key(FLEET, "a"), "tug-state", reliable=True)
    # reliable, as the launcher and the operator declare it; and matched before the put: a put made before
    # b's second subscription has reached a is routed nowhere (seen on a loaded machine: 1000 of 1001)
    cmd_pub = a.declare_publisher(payloads.cmd_key(FLEET), "fleet-cmd", reliable=True)
    while not (pub.matching_status.matching and cmd_pub.matching_status.matching):
        time.sleep(0.01)
    n = 1000
    for i in range(n):
        pub.put(struct.pack("<Id", i, time.monotonic()))
    a.put(payloads.cmd_key(FLEET), b"cmd", "fleet-cmd")
    got = _poll_until(b, lambda g: b.radio is not None and b.received >= n + 1 and b.radio.in_flight == 0
                      and any(s.key.endswith("/state") for s in g), timeout_s=30.0)
    states = [s for s in got if s.key.endswith("/state")]
    cmd = [s for s in got if s.key.endswith("/cmd")]
    assert len(cmd) == 1
    assert b.received == n + 1 and b.radio is not None and b.radio.lost + len(states) == n
    assert 0.2 - 0.05 < b.radio.lost / n < 0.2 + 0.05
    latency = [s.t - struct.unpack("<Id", s.payload)[1] for s in states]
    assert min(latency) >= 0.3


# ------------------------------------------------------------------ router star


def test_router_star_with_three_clients(buses, children, zenoh_endpoint) -> None:
    ep = zenoh_endpoint()
    demo = str(Path(__file__).resolve().parents[2] / "configs" / "demo.toml")  # lease from the config
    router = children("import sys; from tugswarm.router import main; sys.exit(main(sys.argv[1:]))",
                      demo, "--listen", ep)
    clients = [buses("client", connect=[ep]) for _ in range(3)]
    for i, bus in enumerate(clients):
        bus.subscribe(payloads.tug_key_pattern(FLEET))
        bus.declare_publisher(payloads.tug_state_key(FLEET, f"c{i}"), "tug-state")
        assert bus.session.info.routers_zid() and not bus.session.info.peers_zid()
    # Subscriptions reach the others through the router after an unknown delay: put again until every
    # client has heard both others (a fixed sleep before one put was a timing assumption).
    heard: list[set[str]] = [set() for _ in clients]
    deadline = time.monotonic() + 10.0
    while any(len(h) < 2 for h in heard) and time.monotonic() < deadline:
        for i, bus in enumerate(clients):
            bus.put(payloads.tug_state_key(FLEET, f"c{i}"), _state(f"c{i}"))
        time.sleep(0.05)
        for i, bus in enumerate(clients):
            heard[i] |= {payloads.decode("tug-state", s.payload).tug_id for s in bus.poll()}
    for i, h in enumerate(heard):  # each hears exactly the other two (never itself) through the router
        assert h == {f"c{j}" for j in range(3) if j != i}, heard
    router.send_signal(signal.SIGTERM)
    assert router.wait(timeout=5) == 0


def test_router_command_line_errors_exit_2(zenoh_endpoint, tmp_path) -> None:
    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "tugswarm.router", *args], capture_output=True, text=True,
                              timeout=30)

    bad = tmp_path / "bad.toml"
    bad.write_text("schema_version = 1\n[fleet]\nname = 'x/y'\n")
    result = run(str(bad))
    assert result.returncode == 2 and "bad.toml" in result.stderr
    result = run("--listen", "127.0.0.1:7447")
    assert result.returncode == 2 and "listen" in result.stderr
    assert run().returncode == 2  # neither a config nor an endpoint


# ------------------------------------------------------------------ sim clock over zenoh


def test_sim_clock_follower_follows_the_clock_topic(buses, zenoh_endpoint) -> None:
    ep = zenoh_endpoint()
    sitl = buses("peer", listen=[ep])
    daemon = buses("peer", connect=[ep])
    follower = SimClockFollower()
    follower.subscribe(daemon.session, payloads.clock_key(FLEET))
    pub = sitl.declare_publisher(payloads.clock_key(FLEET), "sim-clock")
    while not pub.matching_status.matching:
        time.sleep(0.01)
    pub.put(payloads.encode(SimClock(seq=0, sim_time_s=500.0, speed_factor=10.0)))
    assert follower.wait_ready(5.0)
    t0 = follower.now()
    assert 500.0 <= t0 < 520.0
    follower.sleep_until(t0 + 1.0)  # 1 sim second = 0.1 wall second
    assert follower.now() >= t0 + 1.0


def test_close_is_idempotent_and_a_closed_bus_polls_nothing(zenoh_endpoint) -> None:
    bus = ZenohBus.open("peer", listen=[zenoh_endpoint()])
    bus.subscribe("tugswarm/t/**")
    bus.watch("tugswarm/t/alive/*/*")
    bus.close()
    bus.close()
    assert bus.poll() == [] and bus.poll_presence() == []


def test_a_child_exits_cleanly_on_sigterm(children, zenoh_endpoint) -> None:
    code = r"""
import signal, sys, time
from tugswarm.transport.clock import SimClockFollower
from tugswarm.transport.zenoh_bus import ZenohBus
signal.signal(signal.SIGTERM, lambda *a: sys.exit(0))
with ZenohBus.open("peer", listen=[sys.argv[1]]) as bus:
    SimClockFollower().subscribe(bus.session, "tugswarm/t/clock")  # a callback subscriber
    bus.subscribe("tugswarm/t/**")
    bus.watch("tugswarm/t/alive/*/*")
    print("READY", flush=True)
    while True:
        time.sleep(0.05)
"""
    child = children(code, zenoh_endpoint())
    child.send_signal(signal.SIGTERM)
    assert child.wait(timeout=5) == 0
