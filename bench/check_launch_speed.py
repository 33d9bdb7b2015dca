"""Check: the same live launch at ``--speed 1`` and ``--speed 5`` gives the same outcome.

"The same outcome" (issue 5): the same tugs attached, and each tug's attachment point (its bow contact
point on the hull, barge frame, from the SITL's ground truth) within 5 cm between the two runs. The
demo config (three tugs; a temporary copy on free ports) is launched ``--repeats`` times at each speed,
and every X=1 run is compared with every X=5 run; runs at the same speed are compared with each other
too, which says how much of the difference is the speed and how much is ordinary run-to-run timing.

A live run is not bit-reproducible (the daemons sample a real clock, the OS schedules the processes),
so the check is about the outcome, not the trajectory. The speed at which the daemons stop keeping up
depends on the machine: every run prints its failsafes and the load average.

Run: ``python bench/check_launch_speed.py [--speeds 1,5] [--repeats 1] [--tolerance-m 0.05]``.
Exit 0 when every cross-speed pair agrees, 1 otherwise.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_launch import launch_once  # noqa: E402


def compare(a: dict, b: dict) -> tuple[bool, float | None, str]:
    """(same tugs attached, largest attach-point distance [m] over tugs attached in both, text)."""
    same = a["attached"] == b["attached"]
    dists = []
    for tug, p in a["attach_points_m"].items():
        q = b["attach_points_m"].get(tug)
        if p is not None and q is not None:
            dists.append((math.hypot(p[0] - q[0], p[1] - q[1]), tug))
    worst = max(dists) if dists else None
    text = ", ".join(f"{t} {d * 100:.1f} cm" for d, t in dists)
    return same, (worst[0] if worst else None), text


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--speeds", default="1,5")
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--tolerance-m", type=float, default=0.05)
    args = p.parse_args()
    speeds = [float(s) for s in args.speeds.split(",")]
    print(f"load average: {' '.join(f'{x:.1f}' for x in os.getloadavg())} ({os.cpu_count()} CPUs)")
    runs: dict[float, list[dict]] = {s: [] for s in speeds}
    for _ in range(args.repeats):
        for speed in speeds:
            with tempfile.TemporaryDirectory() as d:
                wall, summary, _launch, rc = launch_once(Path(d), speed)
            runs[speed].append(summary)
            pts = {t: p for t, p in summary["attach_points_m"].items()}
            print(f"speed {speed:g}: exit {rc}, wall {wall:.1f} s, grasp {summary['grasped']} in "
                  f"{summary['time_to_grasp_s']} s, failsafes {summary['failsafes']}, incidents {summary['incidents']},"
                  f" attach points {pts}", flush=True)
    ok = True
    for (sa, ra), (sb, rb) in itertools.combinations(runs.items(), 2):
        for a, b in itertools.product(ra, rb):
            same, worst, text = compare(a, b)
            good = same and worst is not None and worst <= args.tolerance_m
            ok &= good
            print(f"X={sa:g} vs X={sb:g}: same tugs attached: {same}; attach point differences: {text}; "
                  f"{'OK' if good else 'DIFFERENT'} (tolerance {args.tolerance_m * 100:.0f} cm)")
    for speed, rs in runs.items():
        for a, b in itertools.combinations(rs, 2):
            same, worst, text = compare(a, b)
            print(f"X={speed:g} vs X={speed:g} (run to run): same tugs attached: {same}; {text}")
    print(f"load average at end: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
