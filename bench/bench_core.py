"""Benchmark: the tug core's cycle (EKF predicts and updates plus the field for 8 neighbours).

Two measurements, each as p50 / p99 over many cycles, plus a baseline measured in the same run so
the numbers can be compared across machines (this one is 2 cores shared by several engineers):

- ``kernel``: one control cycle's arithmetic: own EKF update (position + velocity) and heading
  update, barge update, the predictions of own, barge and 8 neighbour tracks to "now", and the
  field + boat mapping with all 8 neighbours within range (control.compute).
- ``period``: one full 10 Hz control period through `TugCore.handle`, everything a daemon's core
  does per period at the default rates: a GPS_RAW, a GLOBAL_POSITION, an ATTITUDE, a barge pose and
  8 neighbour states (all updates, gated, counted), then the Tick (predict, staleness, state
  machine, field with 8 neighbours, setpoint, state publication).
- ``baseline``: a filterpy `KalmanFilter` (4 states, 2 measurements) predict + update: the
  smallest honest "Kalman cycle" in the same library.

Each is timed twice: wall time (``perf_counter``) and this thread's CPU time (``thread_time``). On
a shared machine the wall-time tail is mostly time spent waiting for a CPU (the baseline's own p99
shows how much); the CPU-time tail is what the core itself costs. Each figure printed is the median
over ``--repeats`` runs of its per-run percentile (one run's p99 on a loaded machine is noisy).

``--law`` picks the control law (default: the config's ``paper``). The daemon evaluates the law's
one-robot form (``laws.velocity_of_one``; ``capture`` has one since issue 4's second pass,
``law_capture_one.py``); two more rows time the law alone on the kernel's 9 robots: ``law one`` (that
form, own tug and 8 neighbours) and ``law batch`` (``velocities`` of all 9 rows, what the core ran
before the one-robot form existed), so their ratio is measured in the same run.

BLAS threads: run daemons (and this bench) with ``OPENBLAS_NUM_THREADS=1``. The core's matrices are
at most 6x6, far below any size where threads help, and on a machine with 20 daemons on 2 cores a
BLAS thread pool per process only adds contention (and spinning) for nothing. The setting is
printed with the results.

Target (issue 4): cycle p99 <= 1 ms.

Run: ``OPENBLAS_NUM_THREADS=1 python bench/bench_core.py [--cycles N] [--repeats R] [--law NAME]``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from filterpy.kalman import KalmanFilter  # noqa: E402

from tests.helpers import ScriptedVehicle, barge_pose, make_config, neighbour_state  # noqa: E402
from tugswarm.core.control import compute  # noqa: E402
from tugswarm.core.events import Received, Tick  # noqa: E402
from tugswarm.core.laws import velocity_of_one  # noqa: E402
from tugswarm.core.messages import FleetCommandKind  # noqa: E402
from tugswarm.core.modes import Phase  # noqa: E402
from tugswarm.core.node import TugCore  # noqa: E402
from tests.helpers import fleet_command  # noqa: E402

N_NEIGHBOURS = 8
OWN_XY = (0.0, 2.2)


def _ring(t: float) -> list[tuple[str, float, float]]:
    # 8 neighbours 1.2 m around the tug (within ds + 2 rho = 2 m, 0.9 m apart: no contact), turning slowly.
    return [
        (f"n{j}", OWN_XY[0] + 1.2 * math.cos(0.05 * t + j * math.pi / 4), OWN_XY[1] + 1.2 * math.sin(0.05 * t + j * math.pi / 4))
        for j in range(N_NEIGHBOURS)
    ]


def _percentiles(ns: list[int]) -> tuple[float, float]:
    a = np.array(ns, dtype=float) / 1e3
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


class _Timer:
    """Wall and thread-CPU nanoseconds of one measured region."""

    def __init__(self) -> None:
        self.wall: list[int] = []
        self.cpu: list[int] = []

    def __enter__(self) -> _Timer:
        self._w, self._c = time.perf_counter_ns(), time.thread_time_ns()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall.append(time.perf_counter_ns() - self._w)
        self.cpu.append(time.thread_time_ns() - self._c)


def bench_period(cycles: int, law: str = "paper") -> tuple[_Timer, TugCore]:
    cfg = make_config(controller__law=law)  # neighbours need not be in the config: the core hears whoever publishes
    core = TugCore(cfg, "tug1")
    vehicle = ScriptedVehicle(cfg, *OWN_XY, yaw=-math.pi / 2)
    timer, discard = _Timer(), _Timer()
    dt = 0.1
    warmup = 50
    for k in range(cycles + warmup):
        t = k * dt
        events = [vehicle.heartbeat(t)] if k % 10 == 0 else []
        events += [vehicle.gps(t), vehicle.position(t), vehicle.attitude(t), barge_pose(t, k + 1)]
        events += [Received(t=t, message=neighbour_state(t - 0.05, k + 1, i, x, y), key_id=i) for i, x, y in _ring(t)]
        if k == 5:
            events.append(fleet_command(t, 1, FleetCommandKind.START))
        events.append(Tick(t=t))
        with timer if k >= warmup else discard:
            for event in events:
                out = core.handle(event)
        for cmd in out:
            vehicle.command(t, cmd)
    assert core.phase is Phase.APPROACH, core.reason
    assert core.control is not None and core.control.neighbours_used == N_NEIGHBOURS, core.control
    return timer, core


def bench_kernel(core: TugCore, cycles: int) -> _Timer:
    own, barge, table = core.own, core.barge, core.neighbours
    assert own.track is not None and barge.track is not None
    t0 = max(own.track.t, barge.track.t)
    timer = _Timer()
    ids = table.ids()
    for k in range(cycles):
        t = t0 + 0.1 * (k + 1)
        with timer:
            _kernel(core, t, ids)
    return timer


def _kernel(core: TugCore, t: float, ids: list[str]) -> None:
    """One cycle's arithmetic: own fix + heading, barge pose, predictions to t, the field with 8 neighbours."""
    own, barge, table = core.own, core.barge, core.neighbours
    own.update_fix(t, np.array(OWN_XY), np.zeros(2), 0.05)
    own.update_heading(t, -math.pi / 2, 0.0)
    barge.update_pose(t, np.zeros(2), 0.0, np.zeros(2), 0.0)
    o, b = own.estimate(t), barge.estimate(t)
    assert o is not None and b is not None
    # Each neighbour predicted to t (constant velocity), with its attached flag as the tick passes
    # it. Not `field_positions`: the kernel runs past the neighbours' last messages, which would
    # make them stale (the period measurement covers the tick's own path).
    positions = np.array([table.get(i).track.position_at(t) for i in ids])
    attached = np.array([table.holds_still(i) for i in ids], dtype=bool)
    out = compute(o, b, positions, core.hull, core.field, core.law, core.control_params, attached)
    assert out.valid and out.neighbours_used == N_NEIGHBOURS


def bench_baseline(cycles: int) -> _Timer:
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.F = np.array([[1, 0, 0.1, 0], [0, 1, 0, 0.1], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    kf.H = np.eye(2, 4)
    kf.R *= 0.01
    kf.Q *= 1e-4
    z = np.zeros(2)
    timer = _Timer()
    for _ in range(cycles):
        with timer:
            kf.predict()
            kf.update(z)
    return timer


def bench_law(core: TugCore, cycles: int, batch: bool) -> _Timer:
    """The law alone on the kernel's scene (barge at the origin, yaw 0: body frame = world frame)."""
    own = np.array(OWN_XY)
    nbrs = np.array([(x, y) for _, x, y in _ring(0.0)])
    attached = np.zeros(len(nbrs), dtype=bool)
    positions, attached_all = np.vstack([own, nbrs]), np.zeros(len(nbrs) + 1, dtype=bool)
    hull, field, law = core.hull, core.field, core.law
    timer = _Timer()
    for _ in range(cycles // 4 if batch else cycles):
        with timer:
            if batch:
                law.velocities(positions, attached_all, hull, field)
            else:
                velocity_of_one(law, own, nbrs, attached, hull, field)
    return timer


def _run(cycles: int, law: str) -> dict[str, _Timer]:
    period, core = bench_period(cycles, law)
    kernel = bench_kernel(core, cycles)
    return {"baseline": bench_baseline(cycles), "kernel": kernel, "period": period,
            "law one": bench_law(core, cycles, False), "law batch": bench_law(core, cycles, True)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=2000, help="cycles per measurement and repeat")
    parser.add_argument("--repeats", type=int, default=5, help="runs; each figure is the median over runs")
    parser.add_argument("--law", default="paper", help="control law ([controller] law)")
    args = parser.parse_args()
    runs = [_run(args.cycles, args.law) for _ in range(args.repeats)]
    names = ("baseline", "kernel", "period", "law one", "law batch")
    # stats[name] = (wall p50, wall p99, cpu p50, cpu p99), each the median over runs
    stats = {
        name: tuple(statistics.median(v) for v in zip(*(
            (*_percentiles(r[name].wall), *_percentiles(r[name].cpu)) for r in runs
        )))
        for name in names
    }
    print(f"law {args.law}; cycles per measurement: {args.cycles} x {args.repeats} repeats (medians of per-run "
          f"percentiles); neighbours within range: {N_NEIGHBOURS}; load average {_load()}; "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    print(f"{'measurement':<10} {'wall p50':>9} {'wall p99':>9} {'cpu p50':>9} {'cpu p99':>9} {'p50/baseline':>13}  [us]")
    b50 = stats["baseline"][0]
    for name in names:
        w50, w99, c50, c99 = stats[name]
        print(f"{name:<10} {w50:9.1f} {w99:9.1f} {c50:9.1f} {c99:9.1f} {w50 / b50:13.1f}")
    for name in ("kernel", "period"):
        w99, c99 = stats[name][1], stats[name][3]
        verdict = lambda v: "met" if v <= 1000 else "MISSED"  # noqa: E731
        print(f"target p99 <= 1000 us, {name}: wall {verdict(w99)}, cpu {verdict(c99)}")
    # 10 periods a second: the core's share of one CPU at the default rates (p50), for the CPU-per-daemon budget
    print(f"core at 10 Hz with {N_NEIGHBOURS} neighbours: {stats['period'][2] * 10 / 1e6 * 100:.1f} % of one core (cpu p50)")
    print(f"law {args.law} alone, 9 robots: one-robot form {stats['law one'][2]:.1f} us, batch {stats['law batch'][2]:.1f} us "
          f"(cpu p50; batch / one {stats['law batch'][2] / stats['law one'][2]:.1f}x)")


def _load() -> str:
    try:
        return Path("/proc/loadavg").read_text().split()[0]
    except OSError:
        return "?"


if __name__ == "__main__":
    main()
