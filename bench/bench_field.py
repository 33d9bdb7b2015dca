"""Benchmark of the field: one robot (a daemon's call), the batch (a simulation's call) and the
batch inside a simulation loop (Verlet list).

Run: ``python bench/bench_field.py [--quick]``. Prints medians of repeated measurements, both wall
clock and process CPU time: the machine is shared, and CPU time is the less noisy of the two when
other jobs compete for the cores. Also minor page faults per call: on a VM each costs ~2 us, and
fresh numpy temporaries fault once glibc has given heap memory back to the kernel, so the count
explains much of the run-to-run spread. Not a test; nothing here asserts a speed.

1. ``potential`` for one robot with 8 neighbours, all within ds (two of them inside dmin), against
   a plain per-robot numpy implementation of the same formulas measured in the same run (checked
   to agree to 1e-12 first).
2. ``potential_batch`` robot-steps per second at N = 20, 1 000, 10 000, 100 000, robots uniform in
   a square sized for a mean of ~6 neighbours within ds (the measured mean is printed), and
   ``N x potential`` at N = 1 000 for comparison.
3. The neighbour search alone at N = 10 000: the cell list against ``scipy.spatial.cKDTree``
   (build + ``query_pairs``) in the same run.
4. A simulation: ``u = -k grad phi`` limited to 0.5 m/s, dt = 0.05 s, from the same swarms, with
   ``potential_batch`` at every step and with one :class:`BatchField` (Verlet list, rebuilt when a
   robot has moved half the skin); robot-steps per second over the whole run (rebuilds included),
   median of repeated runs. Both give the same trajectory, bit for bit (checked).
"""

from __future__ import annotations

import argparse
import math
import resource
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

from tugswarm.core.field_batch import BatchField
from tugswarm.core.field_pairs import candidate_pairs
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


def _faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def measure(fn: Callable[[], object], number: int, repeat: int) -> tuple[float, float, float]:
    """Median seconds per call over ``repeat`` runs of ``number`` calls, and the mean number of
    minor page faults per call: (wall, cpu, faults)."""
    fn()  # warm up
    walls, cpus = [], []
    f0 = _faults()
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(number):
            fn()
        walls.append((time.perf_counter() - w0) / number)
        cpus.append((time.process_time() - c0) / number)
    return statistics.median(walls), statistics.median(cpus), (_faults() - f0) / (number * repeat)


def _limit(v: np.ndarray, vmax: float) -> np.ndarray:
    """Rows of ``v`` scaled down to at most ``vmax`` in norm."""
    speed = np.hypot(v[:, 0], v[:, 1])
    return v * np.minimum(1.0, vmax / np.maximum(speed, 1e-300))[:, None]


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
    one = measure(lambda: potential(x, nbrs, HULL, PAPER), number, repeat)[:2]
    base = measure(lambda: numpy_potential(x, nbrs, HULL, PAPER), number // 4 or 1, repeat)[:2]
    print("potential(), one robot, 8 neighbours within ds (median of %d x %d calls)" % (repeat, number))
    print(f"  {'':24s}{'wall us':>10s}{'cpu us':>10s}")
    print(f"  {'potential':24s}{one[0] * 1e6:10.1f}{one[1] * 1e6:10.1f}")
    print(f"  {'plain numpy baseline':24s}{base[0] * 1e6:10.1f}{base[1] * 1e6:10.1f}")
    print(f"  {'speed-up':24s}{base[0] / one[0]:10.1f}x{base[1] / one[1]:9.1f}x")

    # ---- batch
    print("\npotential_batch(), uniform swarm sized for ~6 neighbours within ds = 1 (paper params)")
    print(f"  {'N':>7s}{'nbrs':>7s}{'wall ms':>10s}{'cpu ms':>10s}{'steps/s wall':>15s}"
          f"{'steps/s cpu':>14s}{'us/step cpu':>13s}{'faults':>9s}")
    per_step, cases = {}, {}
    for n, number, repeat in ((20, 500, 9), (1000, 40, 9), (10_000, 6, 9), (100_000, 1, 5)):
        pos = swarm(n, rng)
        radius = float(np.max(np.linalg.norm(pos, axis=1))) + 0.5  # corner robots see the wall
        params = FieldParams(1.0, 0.25, 10.0, 2.0, 0.1, radius)
        cases[n] = pos, params
        mean_nbrs = 2 * len(neighbour_pairs(pos, params)[0]) / n
        wall, cpu, faults = measure(lambda: potential_batch(pos, HULL, params),
                                    max(1, int(number * scale)), repeat)
        per_step[n] = cpu / n
        print(f"  {n:7d}{mean_nbrs:7.2f}{wall * 1e3:10.3f}{cpu * 1e3:10.3f}{n / wall:15.3g}"
              f"{n / cpu:14.3g}{cpu / n * 1e6:13.3f}{faults:9.0f}")
        if n == 1000:
            loop = measure(lambda: [potential(pos[i], np.delete(pos, i, 0), HULL, params)
                                    for i in range(n)], 1, 3)
            loop_note = (f"  (N x potential() at N = 1000: {loop[1] * 1e3:.1f} ms cpu, "
                         f"{loop[1] / cpu:.0f}x the batch)")
    print(loop_note)
    print(f"  cost per robot-step, N = 1e5 vs 1e3 (cpu): {per_step[100_000] / per_step[1000]:.2f}x")

    # ---- neighbour search alone
    pos, params = cases[10_000]
    px, py = np.ascontiguousarray(pos[:, 0]), np.ascontiguousarray(pos[:, 1])
    cut = params.neighbour_range * (1.0 + 1e-9)

    def kd_tree() -> np.ndarray:
        tree = cKDTree(pos, balanced_tree=False, compact_nodes=False)
        return tree.query_pairs(cut, output_type="ndarray")

    print("\nneighbour search alone, N = 10000 (median of 9 x 5 calls)")
    print(f"  {'':40s}{'wall ms':>10s}{'cpu ms':>10s}{'faults':>9s}")
    grid = measure(lambda: candidate_pairs(px, py, cut), max(1, int(5 * scale)), 9)
    tree = measure(kd_tree, max(1, int(5 * scale)), 9)
    for name, (wall, cpu, faults) in (("cell list, sorted by (i, j)", grid),
                                      ("cKDTree build + query_pairs, unsorted", tree)):
        print(f"  {name:40s}{wall * 1e3:10.3f}{cpu * 1e3:10.3f}{faults:9.0f}")
    print(f"  {'speed-up (cpu)':40s}{tree[1] / grid[1]:9.1f}x")

    # ---- simulation loop
    print("\nsimulation: u = -k grad phi (<= 0.5 m/s), dt = 0.05 s; robot-steps/s over whole runs")
    print(f"  {'N':>7s}{'steps':>6s}{'':12s}{'wall ms/st':>11s}{'cpu ms/st':>10s}"
          f"{'steps/s wall':>14s}{'steps/s cpu':>13s}{'faults/st':>10s}{'builds':>7s}")
    for n, steps, repeat in ((1000, 60, 5), (10_000, 60, 5), (100_000, 20, 1)):
        pos, params = cases[n]
        steps = max(5, int(steps * scale))
        ends, stats = {}, {}
        for name in ("potential_batch", "BatchField"):
            runs, builds = [], 0
            for _ in range(repeat):
                field = BatchField(HULL, params)
                f0, w0, c0 = _faults(), time.perf_counter(), time.process_time()
                p = pos
                for _ in range(steps):
                    grad = (potential_batch(p, HULL, params) if name == "potential_batch"
                            else field(p))[1]
                    p = p + 0.05 * _limit(-params.k * grad, 0.5)
                runs.append((time.perf_counter() - w0, time.process_time() - c0, _faults() - f0))
                builds = field.builds
            ends[name] = p
            wall = statistics.median(r[0] for r in runs) / steps
            cpu = statistics.median(r[1] for r in runs) / steps
            faults = statistics.median(r[2] for r in runs) / steps
            stats[name] = cpu
            print(f"  {n:7d}{steps:6d}  {name:16s}{wall * 1e3:9.3f}{cpu * 1e3:10.3f}"
                  f"{n / wall:14.3g}{n / cpu:13.3g}{faults:10.0f}"
                  f"{builds if name == 'BatchField' else '':>7}")
        assert np.array_equal(ends["potential_batch"], ends["BatchField"])  # same trajectory
        gain = stats["potential_batch"] / stats["BatchField"]
        print(f"  {'':15s}BatchField speed-up (cpu): {gain:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
