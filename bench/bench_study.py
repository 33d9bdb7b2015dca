"""Trials per second of the Fig. 6 study: trials batched into one simulation vs a per-trial loop.

    python bench/bench_study.py [--horizon 10] [--repeats 3]

Both run the same starts of ``configs/fig6.toml`` (20 robots, the paper's law) for a short horizon; the
baseline simulates one trial at a time (the same code with T = 1), the batched form flattens T trials into
one field evaluation per step. Prints medians over the repeats, wall-clock and CPU time (the machine may
be shared), the speed-up, and the extrapolated cost of the 1000-trial, full-horizon study.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from tugswarm.config import load_config
from tugswarm.core.swarm import simulate
from tugswarm.study import start_positions, swarm_params

ROOT = Path(__file__).resolve().parents[1]


def _timed(fn) -> tuple[float, float]:
    wall, cpu = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=float, default=10.0, help="simulated seconds per trial")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--loop-trials", type=int, default=20, help="trials in the per-trial baseline")
    parser.add_argument("--batch-trials", default="100,1000", help="comma-separated batch sizes")
    args = parser.parse_args()
    cfg = load_config(ROOT / "configs" / "fig6.toml")
    sim = swarm_params(cfg, horizon_s=args.horizon)
    law = cfg.controller.build_law()
    sizes = [int(x) for x in args.batch_trials.split(",")]
    starts = start_positions(cfg, max(sizes + [args.loop_trials]), cfg.fleet.seed)
    print(f"Fig. 6 study: {starts.shape[1]} robots, horizon {args.horizon} s, dt {sim.dt_s} s, "
          f"{sim.steps} steps, {args.repeats} repeats (medians)")

    def loop() -> None:
        for t in range(args.loop_trials):
            simulate(starts[t], cfg.hull, cfg.field, law, sim)

    runs = [_timed(loop) for _ in range(args.repeats)]
    base_wall = args.loop_trials / statistics.median(r[0] for r in runs)
    base_cpu = args.loop_trials / statistics.median(r[1] for r in runs)
    print(f"  per-trial loop  T={args.loop_trials:>5}: {base_wall:8.2f} trials/s wall, {base_cpu:8.2f} trials/s cpu")
    full_steps = swarm_params(cfg).steps
    for size in sizes:
        runs = [_timed(lambda: simulate(starts[:size], cfg.hull, cfg.field, law, sim)) for _ in range(args.repeats)]
        wall = size / statistics.median(r[0] for r in runs)
        cpu = size / statistics.median(r[1] for r in runs)
        robot_steps = size * starts.shape[1] * sim.steps / statistics.median(r[1] for r in runs)
        est = 1000 / cpu * full_steps / sim.steps / 60
        print(f"  batched         T={size:>5}: {wall:8.2f} trials/s wall, {cpu:8.2f} trials/s cpu "
              f"({robot_steps:.3g} robot-steps/s cpu), x{cpu / base_cpu:.1f} vs loop (cpu); "
              f"1000 trials x {cfg.kinematic.horizon_s:.0f} s ~ {est:.1f} min cpu")


if __name__ == "__main__":
    main()
