"""Cost of one control-law evaluation: ``capture`` against the paper's law, measured in the same run.

    python bench/bench_laws.py [--repeats 15]

Prints the median time per call and per robot-step for a single trial (20 robots: what a study step
costs per trial; the daemon's case is the first row, one robot with its neighbours) and for batches of
trials (what ``tugswarm study`` calls), and the ratio capture / paper. Not a test: timing only.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tugswarm.core.field_params import FieldParams
from tugswarm.core.geometry import Hull
from tugswarm.core.law_capture import CaptureLaw
from tugswarm.core.laws import PaperLaw
from tugswarm.core.swarm import random_starts


def _median_call(law, positions, attached, hull, params, groups, repeats: int) -> float:
    law.velocities(positions, attached, hull, params, groups)  # warm-up
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        law.velocities(positions, attached, hull, params, groups)
        times.append(time.perf_counter() - began)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    hull = Hull.rectangle(2.1, 1.05)
    params = FieldParams(ds=1.0, dmin=0.25, nu=10.0, kappa=2.0, k=0.1, workspace_radius=6.0)
    rng = np.random.default_rng(1)
    print(f"{'case':<28} {'paper ms':>9} {'capture ms':>11} {'capture us/robot':>17} {'ratio':>6}")
    for label, trials, robots in (("daemon: 1 robot + 8 nbrs", 1, 9), ("1 trial x 20", 1, 20),
                                  ("100 trials x 20", 100, 20), ("1000 trials x 20", 1000, 20)):
        starts = random_starts(rng, trials, robots, hull, params, (0.0, 0.0), (1.2, 2.2))
        positions = starts.reshape(-1, 2)
        attached = rng.random(len(positions)) < 0.3
        groups = np.repeat(np.arange(trials), robots) if trials > 1 else None
        t_paper = _median_call(PaperLaw(), positions, attached, hull, params, groups, args.repeats)
        t_cap = _median_call(CaptureLaw(), positions, attached, hull, params, groups, args.repeats)
        print(f"{label:<28} {t_paper * 1e3:>9.2f} {t_cap * 1e3:>11.2f} {t_cap / len(positions) * 1e6:>17.1f} "
              f"{t_cap / t_paper:>6.2f}")


if __name__ == "__main__":
    main()
