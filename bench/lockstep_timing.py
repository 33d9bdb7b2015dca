"""How sensitive is the demo's outcome to input timing alone? Lock-step runs with perturbed link latencies.

Lock-step is deterministic, so two runs with one seed land every tug on the same point to the bit. A
live run is not: its messages arrive a few milliseconds earlier or later each time. This measures
what that alone does to the outcome, with everything else (seed, noise, world) fixed: the demo (or
``--config``) in lock-step with the autopilot links' and zenoh's latencies moved by a few ms
(``--variants mavlink_ms/zenoh_ms,...``; the default 2/1 is the lock-step default). Printed per
variant: outcome, time to grasp, attach points; then the largest attach-point difference of every
variant from the first one and the attached-set agreement. No mission logs (``record=False``).

Run: ``python bench/lockstep_timing.py [--variants 2/1,3/1,2/3,5/5,10/10,20/20] [--seed 1]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tugswarm.config import load_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def run_variant(cfg, mavlink_ms: float, zenoh_ms: float) -> tuple[dict, float]:  # noqa: ANN001
    from tugswarm.fleet import rundir
    from tugswarm.fleet.lockstep import LinkModel, Lockstep, LockstepOptions
    from tugswarm.fleet.summary import build_summary

    with tempfile.TemporaryDirectory() as d:
        t0 = time.monotonic()
        engine = Lockstep(cfg, d, LockstepOptions(mavlink=LinkModel(latency_s=mavlink_ms / 1000.0),
                                                  zenoh=LinkModel(latency_s=zenoh_ms / 1000.0), record=False))
        outcome = engine.run()
        rundir.write_statuses(d, engine.monitor.statuses)
        rundir.write_json(Path(d) / rundir.LAUNCH_NAME, {"mode": "lockstep", "reason": outcome.reason,
                                                          "start_t_s": outcome.start_t_s, "end_t_s": outcome.end_t_s,
                                                          "final_t_s": outcome.final_t_s})
        summary = build_summary(d, cfg)
        return summary, time.monotonic() - t0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default=str(ROOT / "configs" / "demo.toml"))
    p.add_argument("--variants", default="2/1,3/1,2/3,5/5,10/10,20/20", help="mavlink_ms/zenoh_ms,...")
    p.add_argument("--seed", type=int, default=None, help="override fleet.seed")
    args = p.parse_args()
    cfg = load_config(args.config)
    if args.seed is not None:
        cfg = dataclasses.replace(cfg, fleet=dataclasses.replace(cfg.fleet, seed=args.seed))
    print(f"load average at start: {' '.join(f'{x:.1f}' for x in os.getloadavg())} ({os.cpu_count()} CPUs); "
          f"{cfg.source}, seed {cfg.fleet.seed}", flush=True)
    results = []
    for v in args.variants.split(","):
        m, z = (float(x) for x in v.split("/"))
        s, wall = run_variant(cfg, m, z)
        results.append((v, s))
        pts = " ".join(f"{t}=({q[0]:+.3f},{q[1]:+.3f})" if q else f"{t}=-" for t, q in s["attach_points_m"].items())
        ttg = s["time_to_grasp_s"]
        print(f"mavlink/zenoh {v:>6} ms: {s['outcome']:<8} grasp {'-' if ttg is None else f'{ttg:6.1f}'} s  "
              f"failsafes {s['failsafes']}  {pts}  ({wall:.0f} s wall)", flush=True)
    ref_v, ref = results[0]
    worst_all = 0.0
    for v, s in results[1:]:
        d = [math.hypot(a[0] - b[0], a[1] - b[1]) for t, a in ref["attach_points_m"].items()
             if a is not None and (b := s["attach_points_m"].get(t)) is not None]
        worst = max(d) if d else math.inf
        worst_all = max(worst_all, worst)
        print(f"{v:>6} vs {ref_v}: same tugs attached {s['attached'] == ref['attached']}; largest attach-point "
              f"difference {worst * 100:.1f} cm")
    print(f"largest difference from the reference over all variants: {worst_all * 100:.1f} cm")
    print(f"load average at end: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
