"""SITL cost: world + N emulated Rovers + MAVLink telemetry, per physics step.

For each fleet size N the full simulation runs in GUIDED, armed, with one registered client per
vehicle (so every default stream is encoded, at Rover's 1 Hz group rates, plus TS_ATTACH at 2 Hz and
HEARTBEAT) and a daemon-like input: a SET_POSITION_TARGET_LOCAL_NED per tug at 10 Hz of sim time,
parsed by the vehicle. No sockets: the bytes stay in memory (the UDP send is the kernel's cost).

Printed (medians of repeated batches, CPU time of this process):
- step cost of the world alone and of the full SITL, per step and per tug;
- the CPU share of one core needed to run at real time (100 Hz physics), and the unpaced speed-up;
- the largest fleet within half a core at real time, and the 20-tug unpaced speed-up (target >= 20x);
- a baseline (a fixed pure-Python loop) measured in the same run, so numbers from a loaded or slower
  machine can be compared: ``ratio`` = step cost / baseline.

Usage: ``python bench/bench_sitl_endpoints.py [--sizes 1,5,10,20,50] [--seconds 4]``
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from sitl.autopilot import Mode  # noqa: E402
from sitl.sim import Sim, SimOptions  # noqa: E402
from sitl.world import World  # noqa: E402
from tugswarm.core.frames import GeoOrigin  # noqa: E402

ORIGIN = GeoOrigin(38.9829, -76.4841, 0.0)
PHYSICS_HZ = 100.0


def _poses(n: int) -> list[tuple[float, float, float]]:
    """A ring around the barge, every tug facing outward: driven ahead, nobody ever touches anybody,
    so the world's contact handling costs the same in both measurements."""
    radius = max(3.0, 0.8 * n / (2 * math.pi))
    return [(radius * math.cos(2 * math.pi * i / n), radius * math.sin(2 * math.pi * i / n), 2 * math.pi * i / n)
            for i in range(n)]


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


def sitl_step_cost(n: int, steps: int, batches: int) -> tuple[float, int]:
    world = World.create(tug_start_poses=_poses(n), barge_start_pose=(0.0, 0.0, 0.0), seed=1, physics_hz=PHYSICS_HZ)
    sim = Sim(world, ORIGIN, list(range(1, n + 1)) + [250], SimOptions(client_timeout_s=1e9))
    clients = [mavlink2.MAVLink(None, srcSystem=i + 1, srcComponent=191) for i in range(n)]
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    for i in range(n + 1):
        sim.receive(i, bytes(gcs.heartbeat_encode(6, 8, 0, 0, 0).pack(gcs)), ("gcs", i))
    while sim.t < 2.0:  # boot
        sim.step()
    for i, ap in enumerate(sim.autopilots[:n]):
        assert ap.set_mode(Mode.GUIDED) and ap.arm(force=True), i
    # outward at 0.1 m/s (NED velocity of the ENU bearing), velocity only: the daemon's usual setpoint
    setpoints = []
    for i, c in enumerate(clients):
        bearing = 2 * math.pi * i / n
        vn, ve = 0.1 * math.sin(bearing), 0.1 * math.cos(bearing)
        setpoints.append(bytes(c.set_position_target_local_ned_encode(0, i + 1, 1, 1, 3559, 0, 0, 0, vn, ve, 0,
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1,5,10,20,50")
    parser.add_argument("--seconds", type=float, default=4.0, help="sim seconds per batch")
    parser.add_argument("--batches", type=int, default=5)
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    steps = round(args.seconds * PHYSICS_HZ)
    baseline = statistics.median(_baseline_s() for _ in range(5))
    dt = 1.0 / PHYSICS_HZ
    print(f"baseline (200k-iteration Python loop): {baseline * 1e3:.1f} ms CPU; physics {PHYSICS_HZ:g} Hz; "
          f"medians of {args.batches} batches of {steps} steps")
    print(f"{'N':>4} {'world us/step':>14} {'sitl us/step':>13} {'us/tug/step':>12} {'core share @1x':>15} "
          f"{'unpaced x':>10} {'ratio':>7} {'datagrams/s':>12}")
    rows = []
    for n in sizes:
        w = world_step_cost(n, steps, args.batches)
        s, datagrams = sitl_step_cost(n, steps, args.batches)
        share = s / dt
        rows.append((n, s, share))
        print(f"{n:>4} {w * 1e6:>14.0f} {s * 1e6:>13.0f} {s / n * 1e6:>12.1f} {share:>15.2f} {dt / s:>10.1f} "
              f"{s / baseline:>7.4f} {datagrams / (steps * args.batches * dt):>12.0f}")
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


if __name__ == "__main__":
    main()
