"""Is the demo's landing ONE mode under small timing and start noise? Lock-step trials of config variants.

A live run differs from the next by milliseconds of message timing and by the cores' estimates at
START (docs/launch.md, "What is still nondeterministic"). Lock-step is deterministic, so here that
noise is put in on purpose, the same draws for every variant: per trial ``k`` the world's seed
(``fleet.seed`` = k: SITL sensor noise, radio loss; ``--fixed-seed`` keeps the config's, as live runs do), the autopilot-link and zenoh latencies (drawn
in 1-6 ms and 0.5-4 ms) and each tug's start (moved by up to ``--jitter-m`` in x and y and
``--jitter-deg`` in yaw). A variant is ``NAME=override;override`` (``section.key=value``, as
``tugswarm replay --set``; ``tug:ID.start_xy_m=[x, y]`` moves one tug), e.g. ``nocorner=controller.law_options.corner_steer=false``; ``NAME=`` is
the config as it is. The first variant is the baseline.

Printed per variant: every trial (time to grasp after START, q/q*, attach points), then the medians,
the landing modes (trials whose attach points are within ``--mode-m`` of each other, greedily), the
largest attach-point distance between any two trials, and the ratio of the median time to grasp
to the baseline's. No mission logs.

Run: ``python bench/demo_robustness.py --trials 12 base= nocorner=controller.law_options.corner_steer=false``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from lockstep_timing import run_variant  # noqa: E402

from tugswarm.config import apply_overrides, load_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def with_overrides(cfg, overrides: list[str]):  # noqa: ANN001
    """``section.key=value`` overrides, and ``tug:ID.key=value`` for one tug's entry (start_xy_m, start_yaw_deg)."""
    import tomllib

    plain = [o for o in overrides if not o.startswith("tug:")]
    cfg = apply_overrides(cfg, plain) if plain else cfg
    for o in overrides:
        if o.startswith("tug:"):
            key, _, value = o[4:].partition("=")
            tug_id, _, attr = key.partition(".")
            v = tomllib.loads(f"v = {value}")["v"]
            v = tuple(float(x) for x in v) if isinstance(v, list) else float(v)
            tugs = tuple(dataclasses.replace(t, **{attr: v}) if t.id == tug_id else t for t in cfg.tugs)
            cfg = dataclasses.replace(cfg, tugs=tugs)
    return cfg


def perturbed(cfg, k: int, jitter_m: float, jitter_deg: float, reseed: bool = True) -> tuple:  # noqa: ANN001
    """Trial ``k``'s config and link latencies [ms] (the same draws whatever the variant)."""
    rng = np.random.default_rng([k, 0xD3])
    mav_ms, zen_ms = float(rng.uniform(1.0, 6.0)), float(rng.uniform(0.5, 4.0))
    tugs = []
    for tug in cfg.tugs:
        dx, dy = rng.uniform(-jitter_m, jitter_m, 2)
        dyaw = rng.uniform(-jitter_deg, jitter_deg)
        tugs.append(dataclasses.replace(tug, start_xy_m=(tug.start_xy_m[0] + dx, tug.start_xy_m[1] + dy),
                                        start_yaw_deg=tug.start_yaw_deg + dyaw))
    if k == 0:  # trial 0: the config exactly, lock-step's default links
        return cfg, 2.0, 1.0
    fleet = dataclasses.replace(cfg.fleet, seed=k) if reseed else cfg.fleet
    return dataclasses.replace(cfg, tugs=tuple(tugs), fleet=fleet), mav_ms, zen_ms


def distance(a: dict, b: dict) -> float:
    """Largest attach-point distance over tugs attached in both; inf if the attached sets differ."""
    pa, pb = a["attach_points_m"], b["attach_points_m"]
    if {t for t, p in pa.items() if p} != {t for t, p in pb.items() if p}:
        return math.inf
    return max((math.dist(pa[t], pb[t]) for t in pa if pa[t]), default=0.0)


def modes(summaries: list[dict], within_m: float) -> list[list[int]]:
    groups: list[list[int]] = []
    for i, s in enumerate(summaries):
        for g in groups:
            if distance(summaries[g[0]], s) <= within_m:
                g.append(i)
                break
        else:
            groups.append([i])
    return groups


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("variants", nargs="+", help="NAME=override;override (NAME= : the config unchanged)")
    p.add_argument("--config", default=str(ROOT / "configs" / "demo.toml"))
    p.add_argument("--trials", type=int, default=12)
    p.add_argument("--jitter-m", type=float, default=0.02)
    p.add_argument("--jitter-deg", type=float, default=2.0)
    p.add_argument("--mode-m", type=float, default=0.05)
    p.add_argument("--fixed-seed", action="store_true", help="keep fleet.seed (a live run's world noise) in every trial")
    p.add_argument("--quiet", action="store_true", help="no per-trial lines")
    args = p.parse_args()
    base = load_config(args.config)
    print(f"load average at start: {' '.join(f'{x:.1f}' for x in os.getloadavg())}; {args.config}, {args.trials} "
          f"trials, start jitter {args.jitter_m} m / {args.jitter_deg} deg, "
          f"{'fixed seed' if args.fixed_seed else 'seed = trial'}", flush=True)
    baseline_ttg = None
    for spec in args.variants:
        name, _, rest = spec.partition("=")
        cfg = with_overrides(base, [o for o in rest.split(";") if o])
        summaries, walls = [], []
        for k in range(args.trials):
            trial_cfg, mav_ms, zen_ms = perturbed(cfg, k, args.jitter_m, args.jitter_deg, not args.fixed_seed)
            t0 = time.monotonic()
            s, _ = run_variant(trial_cfg, mav_ms, zen_ms)
            walls.append(time.monotonic() - t0)
            summaries.append(s)
            if not args.quiet:
                pts = " ".join(f"{t}=({q[0]:+.3f},{q[1]:+.3f})" if q else f"{t}=-" for t, q in s["attach_points_m"].items())
                ttg = s["time_to_grasp_s"]
                print(f"  {name} k={k:<2} {mav_ms:.1f}/{zen_ms:.1f} ms  {s['outcome']:<8} grasp "
                      f"{'-' if ttg is None else f'{ttg:6.1f}'} s  q/q* {s['q_ratio'] or 0:.3f}  "
                      f"collisions {s['collisions']}  {pts}", flush=True)
        grasped = [s for s in summaries if s["grasped"]]
        ttgs = [s["time_to_grasp_s"] for s in grasped]
        med_ttg = statistics.median(ttgs) if ttgs else math.nan
        baseline_ttg = baseline_ttg if baseline_ttg is not None else med_ttg
        spread = max((distance(a, b) for i, a in enumerate(summaries) for b in summaries[i + 1:]), default=0.0)
        groups = modes(summaries, args.mode_m)
        desc = "; ".join(
            f"{len(g)}x " + " ".join(f"{t}=({q[0]:+.2f},{q[1]:+.2f})" if q else f"{t}=-"
                                     for t, q in summaries[g[0]]["attach_points_m"].items())
            for g in sorted(groups, key=len, reverse=True))
        print(f"{name}: grasped {len(grasped)}/{len(summaries)}, time to grasp median {med_ttg:.1f} s "
              f"[{min(ttgs, default=math.nan):.1f}, {max(ttgs, default=math.nan):.1f}] (ratio to baseline "
              f"{med_ttg / baseline_ttg:.2f}), q/q* median {statistics.median(s['q_ratio'] or 0 for s in summaries):.3f} "
              f"min {min(s['q_ratio'] or 0 for s in summaries):.3f}, collisions {sum(s['collisions'] for s in summaries)}, "
              f"largest attach-point spread {spread:.3f} m, {len(groups)} mode(s) within {args.mode_m} m: {desc}; "
              f"wall median {statistics.median(walls):.1f} s/trial", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
