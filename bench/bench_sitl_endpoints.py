"""SITL cost: world + N emulated Rovers + MAVLink telemetry, per physics step.

For each fleet size N the full simulation runs in GUIDED, armed, with two registered clients per tug
(a GCS that sent one HEARTBEAT and a daemon that streams setpoints) and the GCS on the barge tracker:
every default stream is built and encoded at Rover's defaults (every SR0_* group at 1 Hz: SYS_STATUS,
GPS_RAW_INT, NAV_CONTROLLER_OUTPUT, GLOBAL_POSITION_INT, LOCAL_POSITION_NED, SERVO_OUTPUT_RAW,
ATTITUDE, VFR_HUD, SYSTEM_TIME, EKF_STATUS_REPORT; HEARTBEAT 1 Hz; TS_ATTACH NAMED_VALUE_INT 2 Hz),
cut into datagrams for each client; the daemon input is a SET_POSITION_TARGET_LOCAL_NED per tug at
10 Hz of sim time, parsed and applied by the vehicle.

Two transports:
- in memory (default columns): ``Sim.receive`` / ``Sim.poll``, the datagrams are not sent;
- ``--udp``: the real :class:`sitl.server.Server` loop unpaced (``speed=0``: select + recvfrom of
  every socket, physics, ``sendto`` of every datagram to loopback client sockets), the setpoints sent
  from the daemons' own UDP sockets (those ``sendto`` calls run in this process and are counted: about
  one per tug per 10 steps). The clients' receive side is drained between batches, outside the timing.

Printed (medians of repeated batches, CPU time of this process):
- step cost of the world alone and of the full SITL, per step and per tug;
- the CPU share of one core needed to run at real time (100 Hz physics), and the unpaced speed-up;
- the largest fleet within half a core at real time, and the 20-tug unpaced speed-up (target >= 20x);
- a baseline (a fixed pure-Python loop) measured in the same run, so numbers from a loaded or slower
  machine can be compared: ``ratio`` = step cost / baseline.

Usage: ``python bench/bench_sitl_endpoints.py [--sizes 1,5,10,20,50] [--seconds 4] [--udp]``
"""

from __future__ import annotations

import argparse
import io
import math
import os
import socket
import statistics
import time

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from sitl.autopilot import Mode  # noqa: E402
from sitl.server import Endpoint, Server  # noqa: E402
from sitl.sim import Sim, SimOptions  # noqa: E402
from sitl.world import World  # noqa: E402
from tugswarm.core.frames import GeoOrigin  # noqa: E402

from bench_sitl_world import crowd_poses  # noqa: E402  (this directory: one definition of the end-phase rings)

ORIGIN = GeoOrigin(38.9829, -76.4841, 0.0)
PHYSICS_HZ = 100.0


def _poses(n: int) -> list[tuple[float, float, float]]:
    """A ring around the barge, every tug facing outward: driven ahead, nobody ever touches anybody,
    so the world's contact handling costs the same in both measurements."""
    radius = max(3.0, 0.8 * n / (2 * math.pi))
    return [(radius * math.cos(2 * math.pi * i / n), radius * math.sin(2 * math.pi * i / n), 2 * math.pi * i / n)
            for i in range(n)]


def _sysids(n: int) -> list[int]:
    """Tug sysids 1..249 (repeating past 249 tugs: each endpoint is its own link, so a repeat only
    matters to a client that joins two of them), then the barge tracker's 250."""
    return [i % 249 + 1 for i in range(n)] + [250]


def _baseline_s() -> float:
    t0 = time.process_time()
    total = 0
    for i in range(200_000):
        total += i * i % 7
    return time.process_time() - t0


def _median_batches(fn, batches: int) -> float:
    samples = []
    for _ in range(batches):
        t0 = time.process_time()
        fn()
        samples.append(time.process_time() - t0)
    return statistics.median(samples)


def world_step_cost(n: int, steps: int, batches: int) -> float:
    world = World.create(tug_start_poses=_poses(n), barge_start_pose=(0.0, 0.0, 0.0), seed=1, physics_hz=PHYSICS_HZ)
    cmd = np.full((n, 2), 0.05)  # about the thrust of 0.1 m/s ahead

    def batch() -> None:
        for _ in range(steps):
            world.step(cmd)
            world.sensor_readings()
            world.barge_sensor_readings()
    batch()
    return _median_batches(batch, batches) / steps


def sitl_step_cost(n: int, steps: int, batches: int, crowd: bool = False) -> tuple[float, int]:
    poses = crowd_poses(n) if crowd else _poses(n)
    world = World.create(tug_start_poses=poses, barge_start_pose=(0.0, 0.0, 0.0), seed=1, physics_hz=PHYSICS_HZ)
    sysids = _sysids(n)
    sim = Sim(world, ORIGIN, sysids, SimOptions(client_timeout_s=1e9))
    clients = [mavlink2.MAVLink(None, srcSystem=sysids[i], srcComponent=191) for i in range(n)]
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    for i in range(n + 1):
        sim.receive(i, bytes(gcs.heartbeat_encode(6, 8, 0, 0, 0).pack(gcs)), ("gcs", i))
    while sim.t < 2.0:  # boot
        sim.step()
    for i, ap in enumerate(sim.autopilots[:n]):
        assert ap.set_mode(Mode.GUIDED) and ap.arm(force=True), i
    # outward at 0.1 m/s (NED velocity of the ENU bearing), velocity only: the daemon's usual setpoint;
    # crowd: inward (along the bow) at 0.3 m/s
    setpoints = []
    for i, c in enumerate(clients):
        bearing = poses[i][2] if crowd else 2 * math.pi * i / n
        speed = 0.3 if crowd else 0.1
        vn, ve = speed * math.sin(bearing), speed * math.cos(bearing)
        setpoints.append(bytes(c.set_position_target_local_ned_encode(0, sysids[i], 1, 1, 3559, 0, 0, 0, vn, ve, 0,
                                                                      0, 0, 0, 0, 0).pack(c)))
    every = round(PHYSICS_HZ / 10.0)
    sent = [0]

    def batch() -> None:
        for _ in range(steps):
            if sim.world.step_count % every == 0:
                for i, data in enumerate(setpoints):
                    sim.receive(i, data, ("daemon", i))
            poll = sim.is_loop_step
            sim.step()
            if poll:
                for i in range(n + 1):
                    sent[0] += len(sim.poll(i))
    batch()
    sent[0] = 0
    cost = _median_batches(batch, batches) / steps
    return cost, sent[0]


def udp_step_cost(n: int, steps: int, batches: int) -> tuple[float, int]:
    """Like :func:`sitl_step_cost` through the real UDP server loop (unpaced) and loopback sockets."""
    world = World.create(tug_start_poses=_poses(n), barge_start_pose=(0.0, 0.0, 0.0), seed=1, physics_hz=PHYSICS_HZ)
    sysids = _sysids(n)
    sim = Sim(world, ORIGIN, sysids, SimOptions(client_timeout_s=1e9))
    endpoints = [Endpoint(i, f"v{i}", sysids[i], "127.0.0.1", 0) for i in range(n + 1)]
    server = Server(sim, endpoints, speed=0.0, out=io.StringIO())
    addrs = [sock.getsockname() for sock in server.socks]

    def client() -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.setblocking(False)
        return sock

    gcs_socks = [client() for _ in range(n + 1)]
    daemon_socks = [client() for _ in range(n)]
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    for sock, addr in zip(gcs_socks, addrs, strict=True):
        sock.sendto(bytes(gcs.heartbeat_encode(6, 8, 0, 0, 0).pack(gcs)), addr)
    setpoints = []
    for i in range(n):
        c = mavlink2.MAVLink(None, srcSystem=sysids[i], srcComponent=191)
        bearing = 2 * math.pi * i / n
        vn, ve = 0.1 * math.sin(bearing), 0.1 * math.cos(bearing)
        setpoints.append(bytes(c.set_position_target_local_ned_encode(0, sysids[i], 1, 1, 3559, 0, 0, 0, vn, ve, 0,
                                                                      0, 0, 0, 0, 0).pack(c)))

    def send_setpoints(t: float, speed: float) -> None:
        del t, speed
        for sock, data, addr in zip(daemon_socks, setpoints, addrs, strict=False):
            sock.sendto(data, addr)

    received = [0]

    def drain_clients() -> None:
        for sock in gcs_socks + daemon_socks:
            while True:
                try:
                    sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                received[0] += 1

    try:
        server.run(duration_s=2.0)  # boot (the GCS heartbeats register the clients)
        for i, ap in enumerate(sim.autopilots[:n]):
            assert ap.set_mode(Mode.GUIDED) and ap.arm(force=True), i
        server.on_clock, server.clock_period_s = send_setpoints, round(PHYSICS_HZ / 10.0) / PHYSICS_HZ
        samples = []
        server.run(duration_s=steps / PHYSICS_HZ)  # warm-up
        drain_clients()
        received[0] = 0
        for _ in range(batches):
            t0 = time.process_time()
            server.run(duration_s=steps / PHYSICS_HZ)
            samples.append(time.process_time() - t0)
            drain_clients()
        assert all(len(v.clients) == (2 if i < n else 1) for i, v in enumerate(sim.vehicles)), "a client was lost"
        return statistics.median(samples) / steps, received[0]
    finally:
        server.close()
        for sock in gcs_socks + daemon_socks:
            sock.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1,5,10,20,50")
    parser.add_argument("--seconds", type=float, default=4.0, help="sim seconds per batch")
    parser.add_argument("--batches", type=int, default=5)
    parser.add_argument("--udp", action="store_true", help="also run the real UDP server loop over loopback")
    parser.add_argument("--crowd", type=int, default=20, help="tugs in the contact (end-phase) run; 0 = skip")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    steps = round(args.seconds * PHYSICS_HZ)
    baseline = statistics.median(_baseline_s() for _ in range(5))
    dt = 1.0 / PHYSICS_HZ
    print(f"baseline (200k-iteration Python loop): {baseline * 1e3:.1f} ms CPU; physics {PHYSICS_HZ:g} Hz; "
          f"medians of {args.batches} batches of {steps} steps (CPU time); load average {os.getloadavg()[0]:.1f}")
    udp_head = f" {'udp us/step':>12} {'udp x':>6} {'udp rx/s':>9}" if args.udp else ""
    print(f"{'N':>4} {'world us/step':>14} {'sitl us/step':>13} {'us/tug/step':>12} {'core share @1x':>15} "
          f"{'unpaced x':>10} {'ratio':>7} {'datagrams/s':>12}{udp_head} {'load':>5}")
    rows, udp_rows = [], []
    for n in sizes:
        w = world_step_cost(n, steps, args.batches)
        s, datagrams = sitl_step_cost(n, steps, args.batches)
        share = s / dt
        rows.append((n, s, share))
        udp = ""
        if args.udp:
            u, got = udp_step_cost(n, steps, args.batches)
            udp_rows.append((n, u, u / dt))
            udp = f" {u * 1e6:>12.0f} {dt / u:>6.1f} {got / (steps * args.batches * dt):>9.0f}"
        print(f"{n:>4} {w * 1e6:>14.0f} {s * 1e6:>13.0f} {s / n * 1e6:>12.1f} {share:>15.2f} {dt / s:>10.1f} "
              f"{s / baseline:>7.4f} {datagrams / (steps * args.batches * dt):>12.0f}{udp} "
              f"{os.getloadavg()[0]:>5.1f}", flush=True)
    fits = [n for n, _, share in rows if share <= 0.5]
    # per-tug marginal cost from the two largest sizes gives the extrapolated limit
    (n1, s1, _), (n2, s2, _) = rows[-2], rows[-1]
    per_tug = (s2 - s1) / (n2 - n1)
    fixed = s2 - per_tug * n2
    limit = int((0.5 * dt - fixed) / per_tug) if per_tug > 0 else float("inf")
    print(f"largest measured fleet within half a core at real time: {max(fits) if fits else 0} tugs; "
          f"extrapolated: {limit} tugs ({per_tug * 1e6:.1f} us per tug per step + {fixed * 1e6:.0f} us fixed)")
    twenty = [s for n, s, _ in rows if n == 20]
    if twenty:
        print(f"20 tugs unpaced: {dt / twenty[0]:.1f}x real time (target >= 20x)")
    if args.crowd:
        s, _ = sitl_step_cost(args.crowd, steps, args.batches, crowd=True)
        print(f"{args.crowd} tugs packed around the barge, driven in (hull and tug-tug contacts, captures; in memory): "
              f"{s * 1e6:.0f} us/step, {dt / s:.1f}x real time unpaced, {s / dt:.2f} core at 1x; "
              f"load {os.getloadavg()[0]:.1f}")
    if udp_rows:
        fits = [n for n, _, share in udp_rows if share <= 0.5]
        print(f"over UDP: largest measured fleet within half a core: {max(fits) if fits else 0} tugs"
              + "".join(f"; {n} tugs unpaced {dt / u:.1f}x" for n, u, _ in udp_rows if n in (20, 50)))


if __name__ == "__main__":
    main()
