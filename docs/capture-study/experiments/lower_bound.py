"""Time to grasp against a lower bound for any controller (docs/capture-study/lower-bound.md, issue 6).

    python docs/capture-study/experiments/lower_bound.py SCENARIO TRIALS [--seed S] [--no-capture] [--json FILE]

SCENARIO: a name in configs/scenarios (or a path to a config). The starts are the study's own
(``tugswarm.study.start_positions(cfg, TRIALS, seed)``, seed 1 by default: the same trials as
``tugswarm study CONFIG --trials TRIALS --seed 1``). Per trial it computes the bound
(:func:`tugswarm.core.grasp_bound.time_lower_bound`) and, unless ``--no-capture``, runs the capture law on
the same starts (one batched :func:`tugswarm.core.swarm.simulate`, as the study does) for its per-trial
time to grasp. Also an upper bound T_ghost on the *ghost* problem (robots pass through each other en route:
:func:`tugswarm.core.grasp_bound.ghost_upper_bound`). Prints median [q10, q90] of T_lb / straight-line bound,
T_ghost / T_lb, t_capture / T_lb and
t_capture / straight-line bound (the last is the study's ``t/bound``, as a cross-check). ``--json FILE``
writes the per-trial numbers. Imperative shell: reads the config, the clock and prints.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from tugswarm.config import load_config
from tugswarm.core.grasp_bound import ghost_upper_bound, time_lower_bound
from tugswarm.core.swarm import simulate
from tugswarm.study import start_positions, swarm_params


def spread(x: np.ndarray) -> str:
    """``median [q10, q90]`` of the finite values (``-`` if none); also used by central_plan.py, relay_vs_plan.py."""
    x = x[np.isfinite(x)]
    if not x.size:
        return "-"
    q10, med, q90 = np.quantile(x, [0.1, 0.5, 0.9])
    return f"{med:.2f} [{q10:.2f}, {q90:.2f}]"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("trials", type=int)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-capture", action="store_true", help="skip the capture law's run")
    ap.add_argument("--json", type=Path, help="write per-trial numbers here")
    args = ap.parse_args()
    path = Path(args.scenario)
    if not path.exists():
        path = Path("configs/scenarios") / f"{args.scenario}.toml"
    cfg = load_config(path)
    starts = start_positions(cfg, args.trials, args.seed)
    sim = swarm_params(cfg)
    rho, tol = cfg.field.robot_radius, cfg.controller.capture_tolerance_m
    centre_spacing = cfg.field.dmin - cfg.controller.spacing_tolerance_m + 2.0 * rho  # the study's floor
    vmax = sim.speed_limit_mps
    if vmax is None:
        raise SystemExit(f"{path}: kinematic.speed_limit_mps is not set (no time bound without a speed limit)")
    load0 = os.getloadavg()
    began = time.process_time()
    bounds = [time_lower_bound(cfg.hull, s, robot_radius_m=rho, capture_tolerance_m=tol,
                               centre_spacing_m=centre_spacing, vmax_mps=vmax) for s in starts]
    cpu_bound = time.process_time() - began
    began = time.process_time()
    ghost = np.array([ghost_upper_bound(cfg.hull, s, robot_radius_m=rho, capture_tolerance_m=tol,
                                        centre_spacing_m=centre_spacing, vmax_mps=vmax, lower_s=b.t_lb_s)
                      for s, b in zip(starts, bounds)])
    cpu_ghost = time.process_time() - began
    t_lb = np.array([b.t_lb_s for b in bounds])
    straight = np.array([b.straight_line_s for b in bounds])
    t_cap = np.full(len(starts), np.nan)
    cpu_cap = 0.0
    if not args.no_capture:
        began = time.process_time()
        res = simulate(starts, cfg.hull, cfg.field, cfg.controller.build_law("capture"), sim)
        cpu_cap = time.process_time() - began
        t_cap = res.time_to_grasp_s
    b0 = bounds[0]
    print(f"{cfg.source}: {len(starts)} trials, seed {args.seed}, N {starts.shape[1]}, rho {rho}, tol {tol}, "
          f"vmax {vmax}, centre spacing L {centre_spacing:.3f} -> arc spacing L' {b0.spacing_m:.4f}, "
          f"curve C_R {b0.curve_length_m:.3f} m (N L' = {starts.shape[1] * b0.spacing_m:.3f} m)")
    print(f"  T_lb/straight       {spread(t_lb / straight)}   (trials where counting binds: "
          f"{int((t_lb > straight).sum())}/{len(starts)})")
    print(f"  T_lb [s]            {spread(t_lb)}   straight-line [s] {spread(straight)}")
    print(f"  T_ghost/T_lb        {spread(ghost / t_lb)}   (a placement found for robots passing through "
          f"each other; none found: {int(np.isinf(ghost).sum())})")
    if not args.no_capture:
        never = int(np.isnan(t_cap).sum())
        print(f"  t_capture/T_lb      {spread(t_cap / t_lb)}   (never grasped: {never})")
        print(f"  t_capture/straight  {spread(t_cap / straight)}   (the study's t/bound)")
        print(f"  2 x straight / T_lb {spread(2.0 * straight / t_lb)}   (issue 6's target as a multiple of T_lb)")
        below = int((t_cap < t_lb - 1e-9).sum())
        print(f"  trials with t_capture < T_lb (a broken bound): {below}")
    print(f"  cpu: bound {cpu_bound:.1f} s, ghost {cpu_ghost:.1f} s, capture law {cpu_cap:.1f} s; load {load0[0]:.2f} {load0[1]:.2f} "
          f"{load0[2]:.2f} at start, {os.getloadavg()[0]:.2f} at end")
    if args.json:
        rows = [{"trial": i, "t_lb_s": float(t_lb[i]), "straight_line_s": float(straight[i]),
                 "counting_s": bounds[i].counting_s, "ghost_s": float(ghost[i]),
                 "t_capture_s": None if np.isnan(t_cap[i]) else float(t_cap[i])} for i in range(len(starts))]
        args.json.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
