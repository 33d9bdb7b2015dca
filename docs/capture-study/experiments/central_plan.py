"""A central, omniscient plan's time to grasp: an *upper* witness next to the lower bound (lower-bound.md).

    python docs/capture-study/experiments/central_plan.py SCENARIO TRIALS [--of M] [--seed S] [--bounds F] [--json FILE]

Not a controller for the project (it is central and sequential): a witness of what a planner that knows
every start can achieve under the study's own rules, on the study's own starts:

* landing points: the ghost placement (:func:`tugswarm.core.grasp_bound.ghost_upper_bound`'s greedy
  witness at its time) on the curve ``C_R`` (``sd - rho = tol``, then 1 um in), pairwise ``>= L + 1e-5``;
* paths: shortest round a polygon containing the hull grown by ``rho + 2 tol`` to a staging point ``2 tol``
  out along the landing point's normal, then straight in (so no robot attaches on the way round);
* every step of ``dt`` (the scenario's), robots in order of least slack (longest path left first) each take
  the first move of: ``vmax dt`` along the path, half of it, that direction turned by +-30, +-60, +-90
  degrees, none; a move is allowed only if it keeps the robot ``>= L`` (centre distance, the study's
  spacing floor) from every other robot's *current* position, outside the grown hull, inside the
  workspace wall, and (before the
  last leg) ``2 tol`` clear of it (off the capture band). So the spacing floor holds at every step end, as the study checks it;
* a robot within ``tol`` of the hull (``sd - rho <= tol``) is attached and holds, as in the study.

Prints median [q10, q90] of t_plan / straight-line bound, the final q / q* (the study's central optimum), t_plan / T_lb and t_capture / t_plan where a
``lower_bound.py --json`` file of the same trials is given; the smallest pair distance over all steps.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from tugswarm.config import load_config
from tugswarm.core.grasp_bound import (geodesic_lengths, ghost_upper_bound, greedy_placement,
                                       inscribed_offset_polygon, offset_curve)
from tugswarm.core.grasp import max_transfer, optimal_grasp
from tugswarm.study import start_positions

TURNS = [0.0, 0.0, math.pi / 6, -math.pi / 6, math.pi / 3, -math.pi / 3, math.pi / 2, -math.pi / 2]
SCALE = [1.0, 0.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]


def _rot(v: np.ndarray, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _free(a: np.ndarray, b: np.ndarray, poly: np.ndarray, nrm: np.ndarray, c: np.ndarray) -> bool:
    """Segment a-b misses the open convex polygon (separating axes, as geodesic_lengths)."""
    sa, sb = nrm @ a - c, nrm @ b - c
    if ((sa >= -1e-12) & (sb >= -1e-12)).any():
        return True
    d = b - a
    cross = d[0] * (poly[:, 1] - a[1]) - d[1] * (poly[:, 0] - a[0])
    return bool((cross >= -1e-12).all() or (cross <= 1e-12).all())


def plan_trial(cfg, starts: np.ndarray, t_ghost_s: float, horizon_s: float, debug: dict | None = None
               ) -> tuple[float, float, int, float]:
    """(time to grasp or nan, smallest pair distance over the run, hull violations, final q [m])."""
    hull, rho = cfg.hull, cfg.field.robot_radius
    tol, vmax, dt = cfg.controller.capture_tolerance_m, cfg.kinematic.speed_limit_mps, cfg.kinematic.dt_s
    spacing = cfg.field.dmin - cfg.controller.spacing_tolerance_m + 2 * rho
    n = len(starts)
    wall = cfg.field.workspace_radius
    pts, _, _ = offset_curve(hull, rho + tol, 5e-3)
    lim = inscribed_offset_polygon(hull, rho, 8, circumscribed=True)
    g = np.stack([geodesic_lengths(x, pts, lim) for x in starts]) + 2e-9
    for factor in (1.0, 1.002, 1.01, 1.05):  # the 1e-5 extra spacing can need a hair more time
        where = greedy_placement(g <= vmax * t_ghost_s * factor, pts, spacing + 1e-5)
        if where is not None:
            break
    else:
        return math.nan, math.nan, 0, math.nan
    land = pts[where]
    normal = np.array([hull.closest_boundary_point(p).point for p in land])
    normal = (land - normal) / np.hypot(*(land - normal).T)[:, None]
    land = land - 1e-6 * normal  # a hair inside the band: attached despite rounding (spacing kept 1e-5 extra)
    stage = land + 2 * tol * normal
    poly = inscribed_offset_polygon(hull, rho + 2 * tol, 8, circumscribed=True)
    edge = np.roll(poly, -1, axis=0) - poly
    nrm = np.column_stack((edge[:, 1], -edge[:, 0])) / np.hypot(*edge.T)[:, None]
    cc = (poly * nrm).sum(axis=1)
    to_stage = [geodesic_lengths(stage[k], poly, poly) for k in range(n)]  # (K,) from each vertex
    pos = starts.astype(float).copy()
    attached = np.zeros(n, dtype=bool)
    final = np.zeros(n, dtype=bool)
    dmin_run = math.inf
    hull_bad = 0

    def remaining(k: int, p: np.ndarray) -> tuple[float, np.ndarray]:
        if final[k]:
            return float(np.hypot(*(land[k] - p))), land[k]
        if _free(p, stage[k], poly, nrm, cc):
            return float(np.hypot(*(stage[k] - p))) + 2 * tol, stage[k]
        vis = (nrm @ p - cc >= -1e-12)
        vis = vis | np.roll(vis, 1)
        gap = np.hypot(*(poly - p).T)
        via = np.where(vis & (gap > 1e-9), gap + to_stage[k], np.inf)  # at a vertex: on to the next
        j = int(np.argmin(via))
        if not np.isfinite(via[j]):  # in a sliver of the polygon's corner: to the nearest other vertex
            j = int(np.argmin(np.where(gap > 1e-9, gap, np.inf)))
            return float(gap[j] + to_stage[k][j]) + 2 * tol, poly[j]
        return float(via[j]) + 2 * tol, poly[j]

    steps = int(math.ceil(horizon_s / dt))
    for step in range(1, steps + 1):
        left = [remaining(k, pos[k]) if not attached[k] else (-1.0, pos[k]) for k in range(n)]
        order = sorted(np.flatnonzero(~attached), key=lambda k: -left[k][0])
        for k in order:
            length, aim = left[k]
            d = aim - pos[k]
            dist = float(np.hypot(*d))
            if dist < 1e-12:
                continue
            u = d / dist
            others = np.delete(pos, k, axis=0)
            for turn, scale in zip(TURNS, SCALE):
                step_len = min(vmax * dt, dist) * scale
                new = pos[k] + step_len * _rot(u, turn)
                if (np.hypot(*(others - new).T) < spacing + 1e-9).any():
                    continue
                if math.hypot(new[0], new[1]) + rho >= wall:
                    continue
                sd = float(hull.signed_distance(new)) - rho
                if sd < 0 or (not final[k] and sd < 2 * tol - 1e-9):  # off the band until the last leg
                    continue
                pos[k] = new
                break
            if not final[k] and np.hypot(*(stage[k] - pos[k])) < 1e-9:
                final[k] = True
            if float(hull.signed_distance(pos[k])) - rho <= tol:
                attached[k] = True
        dd = np.hypot(*(pos[:, None] - pos[None]).transpose(2, 0, 1)) + np.eye(n) * 1e9
        dmin_run = min(dmin_run, float(dd.min()))
        hull_bad += int((hull.signed_distance(pos) - rho < 0).sum())
        if attached.all():
            return step * dt, dmin_run, hull_bad, float(max_transfer(pos, attached))
    if debug is not None:
        debug.update(pos=pos, attached=attached, final=final, land=land, stage=stage,
                     left=[remaining(k, pos[k]) for k in range(n)])
    return math.nan, dmin_run, hull_bad, math.nan


def _spread(x: np.ndarray) -> str:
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
    ap.add_argument("--of", type=int, help="draw the starts as for this many trials and plan the first TRIALS "
                    "(the study's start draw depends on the trial count; default TRIALS)")
    ap.add_argument("--bounds", type=Path, help="lower_bound.py --json file of the same draw (--of)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    path = Path(args.scenario)
    if not path.exists():
        path = Path("configs/scenarios") / f"{args.scenario}.toml"
    cfg = load_config(path)
    starts = start_positions(cfg, args.of or args.trials, args.seed)[: args.trials]
    rho, tol, vmax = cfg.field.robot_radius, cfg.controller.capture_tolerance_m, cfg.kinematic.speed_limit_mps
    spacing = cfg.field.dmin - cfg.controller.spacing_tolerance_m + 2 * rho
    q_opt = optimal_grasp(cfg.hull, starts.shape[1], cfg.field.dmin, rho).q
    load0 = os.getloadavg()
    began = time.process_time()
    rows = []
    for i, s in enumerate(starts):
        straight = float(np.maximum(cfg.hull.distance(s) - rho - tol, 0).max()) / vmax
        ghost = ghost_upper_bound(cfg.hull, s, robot_radius_m=rho, capture_tolerance_m=tol,
                                  centre_spacing_m=spacing, vmax_mps=vmax, lower_s=straight)
        t, dmin_run, bad, q = plan_trial(cfg, s, ghost, cfg.kinematic.horizon_s)
        rows.append({"trial": i, "straight_line_s": straight, "ghost_s": ghost, "t_plan_s": t, "q_ratio": q / q_opt,
                     "min_pair_distance": dmin_run, "hull_violations": bad})
    cpu = time.process_time() - began
    t_plan = np.array([r["t_plan_s"] for r in rows])
    straight = np.array([r["straight_line_s"] for r in rows])
    print(f"{cfg.source}: {len(rows)} trials (of a draw of {args.of or args.trials}), seed {args.seed}, spacing floor (centres) {spacing:.3f}")
    print(f"  t_plan/straight     {_spread(t_plan / straight)}   (not grasped in {cfg.kinematic.horizon_s} s: "
          f"{int(np.isnan(t_plan).sum())})")
    qr = np.array([r["q_ratio"] for r in rows])
    print(f"  q/q*                {_spread(qr)}   min {np.nanmin(qr) if np.isfinite(qr).any() else math.nan:.3f} "
          "(the plan places for time, not grasp quality)")
    print(f"  min pair distance   {min(r['min_pair_distance'] for r in rows):.4f}   hull violations "
          f"{sum(r['hull_violations'] for r in rows)}")
    if args.bounds:
        b = [json.loads(x) for x in args.bounds.read_text().splitlines()][: len(rows)]
        t_lb = np.array([r["t_lb_s"] for r in b])
        t_cap = np.array([np.nan if r["t_capture_s"] is None else r["t_capture_s"] for r in b])
        print(f"  t_plan/T_lb         {_spread(t_plan / t_lb)}")
        print(f"  t_capture/t_plan    {_spread(t_cap / t_plan)}")
    print(f"  cpu {cpu:.1f} s; load {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} at start, "
          f"{os.getloadavg()[0]:.2f} at end")
    if args.json:
        args.json.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
