"""Benchmark of the field: one robot (a daemon's call) and the batch (a simulation's call).

Run: ``python bench/bench_field.py [--quick]``. Prints medians of repeated measurements, both wall
clock and process CPU time: the machine is shared, and CPU time is the less noisy of the two when
other jobs compete for the cores. Not a test; nothing here asserts a speed.

1. ``potential`` for one robot with 8 neighbours, all within ds (two of them inside dmin), against
   a plain per-robot numpy implementation of the same formulas measured in the same run (checked
   to agree to 1e-12 first).
2. ``potential_batch`` robot-steps per second at N = 20, 1 000, 10 000, 100 000, robots uniform in
   a square sized for a mean of ~6 neighbours within ds (the measured mean is printed), and
   ``N x potential`` at N = 1 000 for comparison.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np

from tugswarm.field import FieldParams, Hull, neighbour_pairs, potential, potential_batch

HULL = Hull.rectangle(2.0, 1.0)
PAPER = FieldParams(ds=1.0, dmin=0.25, nu=10.0, kappa=2.0, k=0.1, workspace_radius=6.0)


def numpy_potential(
    x: np.ndarray, nbrs: np.ndarray, hull: Hull, p: FieldParams
) -> tuple[float, np.ndarray]:
    """Baseline: the same field written the plain numpy way for one robot (arrays over the
    neighbours and over the hull's edges, no Python loops)."""
    ds, rho = p.ds, p.robot_radius
    # obstacles: workspace wall, then the neighbours within ds (clearances)
    diff = x - nbrs
    dist = np.sqrt(np.sum(diff * diff, axis=1))
    m = dist - 2 * rho < ds
    rn = np.sqrt(x @ x)
    d = np.concatenate(([p.workspace_radius - rn - rho], dist[m] - 2 * rho))
    s = np.vstack((-x / rn, diff[m] / dist[m, None]))
    keep = d < ds
    d, s = d[keep], s[keep]
    u = d * d - ds * ds
    den = u * u + 1.0
    b = np.maximum(1.0 - p.b_scale * u * u / den, 0.0)
    db = -(p.b_scale * 4.0 * d * u) / (den * den)
    prefix = np.cumprod(np.concatenate(([1.0], b[:-1])))
    suffix = np.cumprod(np.concatenate(([1.0], b[::-1][:-1])))[::-1]
    beta = float(np.prod(b))
    grad_beta = (prefix * suffix * db) @ s
    # goal: closest boundary point over all edges at once
    a, t, lengths = hull.vertices, hull.tangents, hull.edge_lengths
    sk = np.clip(np.sum((x - a) * t, axis=1), 0.0, lengths)
    feet = a + sk[:, None] * t
    k = int(np.argmin(np.sum((x - feet) ** 2, axis=1)))
    rbar = feet[k]
    inside = bool(np.all(np.sum((x - a) * hull.normals, axis=1) <= 0.0))
    sd = np.sqrt(np.sum((x - rbar) ** 2)) * (-1.0 if inside else 1.0)
    e = sd - rho
    grad_gamma = 2.0 * (e / sd) * (x - rbar)
    gamma = e * e
    pair = d[1:] if d.size and keep[0] else d  # c_ij: neighbours only
    sp = s[1:] if d.size and keep[0] else s
    cm = pair <= p.dmin
    tc = p.dmin - pair[cm]
    gamma += p.nu * np.sum(tc**3)
    grad_gamma = grad_gamma + ((-3.0 * p.nu * tc**2)[:, None] * sp[cm]).sum(axis=0)
    nrb = np.sqrt(rbar @ rbar)
    gamma += (hull.r_max - nrb) ** 2
    if 0.0 < sk[k] < lengths[k]:
        grad_gamma = grad_gamma - 2 * (hull.r_max - nrb) * (t[k] @ rbar) / nrb * t[k]
    damp = math.exp(-(beta ** (1 / p.kappa)))
    rep = gamma / p.kappa * beta ** (1 / p.kappa - 1)
    return float(gamma * damp), damp * (grad_gamma - rep * grad_beta)


def measure(fn: Callable[[], object], number: int, repeat: int) -> tuple[float, float]:
    """Median seconds per call over ``repeat`` runs of ``number`` calls: (wall, cpu)."""
    fn()  # warm up
    walls, cpus = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(number):
            fn()
        walls.append((time.perf_counter() - w0) / number)
        cpus.append((time.process_time() - c0) / number)
    return statistics.median(walls), statistics.median(cpus)


def swarm(n: int, rng: np.random.Generator, mean_neighbours: float = 6.0) -> np.ndarray:
    side = math.sqrt(n * math.pi * PAPER.ds**2 / mean_neighbours)
    return rng.uniform(-side / 2, side / 2, size=(n, 2))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    args = parser.parse_args(argv)
    scale = 0.2 if args.quick else 1.0
    rng = np.random.default_rng(2008)

    # ---- one robot, 8 neighbours
    x = np.array([1.7, 1.1])
    ang = rng.uniform(0, 2 * np.pi, 8)
    rad = np.concatenate(([0.15, 0.2], rng.uniform(0.3, 0.95, 6)))
    nbrs = x + rad[:, None] * np.column_stack((np.cos(ang), np.sin(ang)))
    fast, slow = potential(x, nbrs, HULL, PAPER), numpy_potential(x, nbrs, HULL, PAPER)
    assert abs(fast[0] - slow[0]) <= 1e-12 * abs(slow[0])
    assert np.allclose(fast[1], slow[1], rtol=1e-12, atol=1e-12)
    number, repeat = int(4000 * scale) or 1, 9
    one = measure(lambda: potential(x, nbrs, HULL, PAPER), number, repeat)
    base = measure(lambda: numpy_potential(x, nbrs, HULL, PAPER), number // 4 or 1, repeat)
    print("potential(), one robot, 8 neighbours within ds (median of %d x %d calls)" % (repeat, number))
    print(f"  {'':24s}{'wall us':>10s}{'cpu us':>10s}")
    print(f"  {'potential':24s}{one[0] * 1e6:10.1f}{one[1] * 1e6:10.1f}")
    print(f"  {'plain numpy baseline':24s}{base[0] * 1e6:10.1f}{base[1] * 1e6:10.1f}")
    print(f"  {'speed-up':24s}{base[0] / one[0]:10.1f}x{base[1] / one[1]:9.1f}x")

    # ---- batch
    print("\npotential_batch(), uniform swarm sized for ~6 neighbours within ds = 1 (paper params)")
    print(f"  {'N':>7s}{'nbrs':>7s}{'wall ms':>10s}{'cpu ms':>10s}{'steps/s wall':>15s}"
          f"{'steps/s cpu':>14s}{'us/step cpu':>13s}")
    per_step = {}
    for n, number, repeat in ((20, 500, 9), (1000, 40, 9), (10_000, 6, 9), (100_000, 1, 5)):
        pos = swarm(n, rng)
        radius = float(np.max(np.linalg.norm(pos, axis=1))) + 0.5  # corner robots see the wall
        params = FieldParams(1.0, 0.25, 10.0, 2.0, 0.1, radius)
        mean_nbrs = 2 * len(neighbour_pairs(pos, params)[0]) / n
        wall, cpu = measure(lambda: potential_batch(pos, HULL, params),
                            max(1, int(number * scale)), repeat)
        per_step[n] = cpu / n
        print(f"  {n:7d}{mean_nbrs:7.2f}{wall * 1e3:10.3f}{cpu * 1e3:10.3f}{n / wall:15.3g}"
              f"{n / cpu:14.3g}{cpu / n * 1e6:13.3f}")
        if n == 1000:
            loop = measure(lambda: [potential(pos[i], np.delete(pos, i, 0), HULL, params)
                                    for i in range(n)], 1, 3)
            loop_note = (f"  (N x potential() at N = 1000: {loop[1] * 1e3:.1f} ms cpu, "
                         f"{loop[1] / cpu:.0f}x the batch)")
    print(loop_note)
    print(f"  cost per robot-step, N = 1e5 vs 1e3 (cpu): {per_step[100_000] / per_step[1000]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
