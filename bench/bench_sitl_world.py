"""Benchmark: cost of one SITL world physics step against fleet size.

Measures ``World.step`` plus draining the sensor readings (what the SITL does every physics step) for
N = 1, 6, 20, 50, 200 tugs, in two scenarios:

* ``cruise``: tugs on a ring around the barge, driving in gentle curves (no contacts): the approach phase;
* ``crowd``: tugs packed bow-to-stern around the barge, all pushing in (tug-tug and hull contacts every
  step, some captured): the end phase, the contact code's worst case.

For each: the median over repeats of wall time and of process CPU time per step (the machine is shared:
CPU time is what a step costs this process; wall time includes waiting for a core), the cost per tug, and
the implied real-time factor at the physics rate. "Runs in real time using half a core" means the CPU
time per step is at most half the physics period; the largest such N is found by bisection on the
cruise scenario. Baseline (same run, same machine state): the same tug model written as a per-tug
Python loop with plain floats, RK4, no contacts or sensors - the obvious non-vectorised implementation;
the ratio says what vectorising buys at each N.

Run: ``python bench/bench_sitl_world.py [--quick]``. Prints a table; quote the medians.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.contact import ContactParams  # noqa: E402
from sitl.dynamics import TugModelParams, derived_numbers, mass_matrices  # noqa: E402
from sitl.world import World  # noqa: E402

SIZES = (1, 6, 20, 50, 200)


def cruise_world(n: int, integrator: str) -> tuple[World, object]:
    radius = max(3.0, 1.2 * n / (2.0 * math.pi))  # >= 1.2 m between neighbours: no contacts
    ang = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    poses = np.column_stack((radius * np.cos(ang), radius * np.sin(ang), ang + np.pi / 2))
    w = World.create(tug_start_poses=poses, seed=1, integrator=integrator,
                     contact_params=ContactParams(workspace_radius_m=radius + 20.0))
    phase = np.arange(n) * 0.37

    def commands(k: int) -> np.ndarray:
        steer = 0.05 * np.sin(0.01 * k + phase)
        return np.column_stack((0.25 - steer, 0.25 + steer))  # ~0.6 m/s, weaving

    return w, commands


def crowd_poses(n: int) -> list[tuple[float, float, float]]:
    """Rings of ``n`` tugs 0.5 m apart (touching discs) around the barge, every bow at its centre: the end
    phase (driven in, they touch the hull and each other every step). Also used by bench_sitl_endpoints.py
    and sitl_golden.py."""
    poses, ring = [], 0
    while len(poses) < n:
        radius = 1.45 + 0.5 * ring
        k = min(n - len(poses), int(2.0 * math.pi * radius / 0.5))
        ang = np.linspace(0.0, 2.0 * np.pi, k, endpoint=False) + 0.1 * ring
        poses += [(radius * math.cos(a), radius * math.sin(a), a + math.pi) for a in ang]
        ring += 1
    return poses


def crowd_world(n: int, integrator: str) -> tuple[World, object]:
    poses = crowd_poses(n)  # all pushing inwards
    w = World.create(tug_start_poses=poses, seed=1, integrator=integrator,
                     contact_params=ContactParams(workspace_radius_m=50.0))
    cmd = np.full((n, 2), 0.3)
    return w, (lambda k: cmd)


def measure(w: World, commands, steps: int, repeats: int) -> tuple[float, float]:
    k = 0
    for _ in range(20):  # warm-up
        w.step(commands(k))
        w.sensor_readings()
        w.barge_sensor_readings()
        k += 1
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            w.step(commands(k))
            w.sensor_readings()
            w.barge_sensor_readings()
            k += 1
        walls.append((time.perf_counter() - t0) / steps)
        cpus.append((time.process_time() - c0) / steps)
    return statistics.median(walls), statistics.median(cpus)


def baseline_step_cost(n: int, steps: int, repeats: int) -> float:
    """Per-tug Python-float RK4 of the same model (explicit formulas), CPU time per step."""
    p = TugModelParams()
    m, mxg, a11, a22 = p.mass_kg, p.mass_kg * p.x_g_m, p.added_mass_surge_kg, p.added_mass_sway_kg
    dl = (p.surge_lin_nspm, p.sway_lin_nspm, p.yaw_lin_nms)
    dq = (p.surge_quad_ns2pm2, p.sway_quad_ns2pm2, p.yaw_quad_nms2)
    mi = np.linalg.inv(sum(mass_matrices(p))).tolist()
    tf, tr, arm = p.thrust_forward_max_n, p.thrust_astern_max_n, p.prop_lateral_offset_m
    alpha = 1.0 - math.exp(-0.01 / p.thruster_time_constant_s)
    tugs = [[0.0, 0.0, 0.1 * i, 0.0, 0.0, 0.0, 0.0, 0.0] for i in range(n)]  # x y psi u v r left right

    def deriv(psi, u, v, r, x_f, n_f):
        h2 = m * v + mxg * r
        f0 = x_f - (dl[0] + dq[0] * abs(u)) * u + r * (h2 + a22 * v)
        f1 = -(dl[1] + dq[1] * abs(v)) * v - r * (m * u + a11 * u)
        f2 = n_f - (dl[2] + dq[2] * abs(r)) * r - mxg * u * r - (a22 - a11) * u * v
        c, s = math.cos(psi), math.sin(psi)
        return (c * u - s * v, s * u + c * v, r, mi[0][0] * f0,
                mi[1][1] * f1 + mi[1][2] * f2, mi[2][1] * f1 + mi[2][2] * f2)

    def step(dt=0.01):
        for t in tugs:
            t[6] += alpha * (0.3 - t[6])
            t[7] += alpha * (0.32 - t[7])
            tl = t[6] * (tf if t[6] >= 0 else tr)
            trr = t[7] * (tf if t[7] >= 0 else tr)
            x_f, n_f = tl + trr, arm * (trr - tl)
            y0 = t[:6]
            k1 = deriv(y0[2], y0[3], y0[4], y0[5], x_f, n_f)
            y1 = [y0[i] + 0.5 * dt * k1[i] for i in range(6)]
            k2 = deriv(y1[2], y1[3], y1[4], y1[5], x_f, n_f)
            y2 = [y0[i] + 0.5 * dt * k2[i] for i in range(6)]
            k3 = deriv(y2[2], y2[3], y2[4], y2[5], x_f, n_f)
            y3 = [y0[i] + dt * k3[i] for i in range(6)]
            k4 = deriv(y3[2], y3[3], y3[4], y3[5], x_f, n_f)
            for i in range(6):
                t[i] = y0[i] + dt / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])

    cpus = []
    for _ in range(repeats):
        c0 = time.process_time()
        for _ in range(steps):
            step()
        cpus.append((time.process_time() - c0) / steps)
    return statistics.median(cpus)


def largest_half_core_n(integrator: str, physics_hz: float, steps: int, repeats: int) -> tuple[int, float]:
    """Largest N whose cruise step costs <= half a core at ``physics_hz`` (bisection on CPU time)."""
    budget = 0.5 / physics_hz
    lo, hi = 1, 256
    while measure(*cruise_world(hi, integrator), steps, repeats)[1] <= budget and hi < 16384:
        lo, hi = hi, hi * 2
    cost_lo = measure(*cruise_world(lo, integrator), steps, repeats)[1]
    while hi - lo > max(2, lo // 20):
        mid = (lo + hi) // 2
        cost = measure(*cruise_world(mid, integrator), steps, repeats)[1]
        if cost <= budget:
            lo, cost_lo = mid, cost
        else:
            hi = mid
    return lo, cost_lo


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    ap.add_argument("--integrator", default="both", choices=("rk4", "semi_implicit", "both"))
    args = ap.parse_args()
    steps, repeats = (100, 3) if args.quick else (200, 7)
    hz = 100.0
    d = derived_numbers(TugModelParams())
    print(f"tug: {d['length_m']} m, {d['mass_kg']:.2f} kg, bollard {d['bollard_thrust_pair_n']:.2f} N, "
          f"top speed {d['terminal_speed_mps']:.2f} m/s; physics {hz:g} Hz; "
          f"median of {repeats} x {steps} steps; CPU = process time")
    integrators = ("rk4", "semi_implicit") if args.integrator == "both" else (args.integrator,)
    for integ in integrators:
        print(f"\nintegrator = {integ}")
        print(f"{'scenario':8} {'N':>4} {'wall us/step':>13} {'cpu us/step':>12} {'cpu us/tug':>11} "
              f"{'RTF cpu':>8} {'RTF wall':>9} {'baseline cpu':>13} {'speedup':>8}")
        for scen, build in (("cruise", cruise_world), ("crowd", crowd_world)):
            for n in SIZES:
                w, cmd = build(n, integ)
                wall, cpu = measure(w, cmd, steps, repeats)
                base = baseline_step_cost(n, max(10, steps // 4), repeats) if scen == "cruise" else float("nan")
                print(f"{scen:8} {n:4d} {wall * 1e6:13.0f} {cpu * 1e6:12.0f} {cpu * 1e6 / n:11.1f} "
                      f"{1.0 / (hz * cpu):8.1f} {1.0 / (hz * wall):9.1f} {base * 1e6:13.0f} "
                      f"{base / cpu if base == base else float('nan'):8.1f}")
        n_max, cost = largest_half_core_n(integ, hz, max(50, steps // 2), repeats)
        print(f"largest N in real time on half a core ({integ}, cruise, CPU <= {0.5e6 / hz:.0f} us/step): "
              f"N = {n_max} ({cost * 1e6:.0f} us/step)")


if __name__ == "__main__":
    main()
