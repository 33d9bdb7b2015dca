"""A central, omniscient plan's time to grasp: an *upper* witness next to the lower bound (lower-bound.md).

    python docs/capture-study/experiments/central_plan.py SCENARIO TRIALS [--of M] [--seed S] [--bounds F] [--json FILE]

Not a controller for the project (it is central and sequential): a witness of what a planner that knows
every start can achieve under the study's own rules, on the study's own starts:

* landing points: ``ghost``, the ghost placement
  (:func:`tugswarm.core.grasp_bound.ghost_upper_bound`'s greedy witness at its time) on the curve ``C_R``
  (``sd - rho = tol``), pairwise ``>= L + 1e-5``; or ``optimum``, the study's central optimum ``q*``
  (:func:`tugswarm.core.grasp.optimal_grasp`) moved out to ``C_R``, assigned by bottleneck matching on the
  path lengths; either then 1 um in (attached despite rounding);
* paths: shortest round a polygon containing the hull grown by ``rho + 2 tol`` (lane ``near``) or by
  ``rho + tol + 1.05 L`` (lane ``out``: outside the attached robots) to a staging point just beyond it on
  the landing point's normal, then straight in (robots starting inside the lane go straight to the staging
  point when that clears the hull grown by ``rho + 2 tol``, else straight out to the lane);
* every step of ``dt`` (the scenario's), robots in order of least slack (longest path left first) each take
  the first move of: ``vmax dt`` along the path, half of it, that direction turned by +-30, +-60, +-90
  degrees, none; a move is allowed only if it keeps the robot ``>= L`` (centre distance, the study's
  spacing floor) from every other robot's *current* position, outside the grown hull, inside the
  workspace wall, and (before the last leg) ``2 tol`` clear of it (off the capture band). So the spacing
  floor holds at every step end, as the study checks it;
* a robot within ``tol`` of the hull (``sd - rho <= tol``) is attached and holds, as in the study.

Each trial is planned four ways (landing ghost / optimum x lane near / out); every one is a valid plan, so
the best of them is the witness. Prints, per way and for the best of all and the best landing on q*,
median [q10, q90] of t_plan / straight-line bound, trials not grasped within the horizon (the greedy
rule deadlocked: not a proof of anything), the final q / q* (the study's central optimum); the smallest
pair distance over every step of every plan; and against a ``lower_bound.py --json`` file of the same
trials, t_capture / t_plan.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from tugswarm.config import load_config
from tugswarm.core.grasp_bound import (geodesic_lengths, ghost_upper_bound, greedy_placement,
                                       inscribed_offset_polygon, offset_curve)
from tugswarm.core.grasp import max_transfer, optimal_grasp
from tugswarm.study import start_positions

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling script lower_bound.py
from lower_bound import spread  # noqa: E402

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


def _ghost_landing(cfg, starts: np.ndarray, t_ghost_s: float) -> np.ndarray | None:
    """(N, 2) landing points on C_R, one per robot in start order: the ghost placement's greedy witness."""
    hull, rho = cfg.hull, cfg.field.robot_radius
    tol, vmax = cfg.controller.capture_tolerance_m, cfg.kinematic.speed_limit_mps
    spacing = cfg.field.dmin - cfg.controller.spacing_tolerance_m + 2 * rho
    pts, _, _ = offset_curve(hull, rho + tol, 5e-3)
    lim = inscribed_offset_polygon(hull, rho, 8, circumscribed=True)
    g = np.stack([geodesic_lengths(x, pts, lim) for x in starts]) + 2e-9
    for factor in (1.0, 1.002, 1.01, 1.05):  # the 1e-5 extra spacing can need a hair more time
        where = greedy_placement(g <= vmax * t_ghost_s * factor, pts, spacing + 1e-5)
        if where is not None:
            return pts[where]
    return None


def _optimum_landing(cfg, starts: np.ndarray, optimum: np.ndarray) -> np.ndarray:
    """The central optimum's contact points (grasp.optimal_grasp, centres at ``rho``) moved out to C_R (which
    keeps their spacing: the outer-point lemma with equal heights), assigned to the robots by bottleneck
    matching on the hull-avoiding path length (smallest possible longest path)."""
    from scipy.optimize import linear_sum_assignment
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    hull, rho, tol = cfg.hull, cfg.field.robot_radius, cfg.controller.capture_tolerance_m
    near = [hull.closest_boundary_point(p) for p in optimum]
    foot = np.array([b.point for b in near])
    nrm = optimum - foot
    size = np.hypot(*nrm.T)
    on = size < 1e-9  # rho = 0: the optimum is on the hull (often at a vertex): its own normal (the bisector)
    nrm[on] = np.array([b.normal for b in near])[on]
    nrm[~on] /= size[~on, None]
    pts = foot + (rho + tol) * nrm
    lim = inscribed_offset_polygon(hull, rho, 8, circumscribed=True)
    g = np.stack([geodesic_lengths(x, pts, lim) for x in starts])  # (robots, points)
    values = np.unique(g)
    lo, hi = 0, len(values) - 1
    while lo < hi:  # the smallest threshold with a perfect matching
        mid = (lo + hi) // 2
        match = maximum_bipartite_matching(csr_matrix(g <= values[mid]), perm_type="column")
        lo, hi = (mid + 1, hi) if (match < 0).any() else (lo, mid)
    # among bottleneck-optimal matchings, the one with the least total path (fewer crossings)
    cost = np.where(g <= values[lo], g, 1e6)
    rows, cols = linear_sum_assignment(cost)
    out = np.empty_like(pts)
    out[rows] = pts[cols]
    return out


def plan_trial(cfg, starts: np.ndarray, land: np.ndarray | None, horizon_s: float, lane_out: bool = True,
               debug: dict | None = None) -> tuple[float, float, int, float]:
    """(time to grasp or nan, smallest pair distance over the run, hull violations, final q [m]) of the plan
    that lands robot ``k`` at ``land[k]`` (on C_R)."""
    if land is None:
        return math.nan, math.nan, 0, math.nan
    hull, rho = cfg.hull, cfg.field.robot_radius
    tol, vmax, dt = cfg.controller.capture_tolerance_m, cfg.kinematic.speed_limit_mps, cfg.kinematic.dt_s
    spacing = cfg.field.dmin - cfg.controller.spacing_tolerance_m + 2 * rho
    n = len(starts)
    wall = cfg.field.workspace_radius
    normal = np.array([hull.closest_boundary_point(p).point for p in land])
    normal = (land - normal) / np.hypot(*(land - normal).T)[:, None]
    land = land - 1e-6 * normal  # a hair inside the band: attached despite rounding (spacing kept 1e-5 extra)
    # the lane: round a polygon containing the hull grown by rho + tol + 1.05 L, so a robot in transit passes
    # outside the attached ones (1-Lipschitz distance: >= 1.05 L from any of them); then straight in
    lane = tol + 1.05 * spacing if lane_out else 2 * tol
    stage = land + (lane + 0.01 - tol) * normal

    def polygon(offset: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q = inscribed_offset_polygon(hull, offset, 8, circumscribed=True)
        e = np.roll(q, -1, axis=0) - q
        nn = np.column_stack((e[:, 1], -e[:, 0])) / np.hypot(*e.T)[:, None]
        return q, nn, (q * nn).sum(axis=1)

    poly, nrm, cc = polygon(rho + lane)
    inner = polygon(rho + 2 * tol)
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
            return float(np.hypot(*(stage[k] - p))) + lane, stage[k]
        if (nrm @ p - cc < 0).all():  # inside the lane: straight to the stage if clear, else out to the lane
            if _free(p, stage[k], *inner):
                return float(np.hypot(*(stage[k] - p))) + lane, stage[k]
            q = np.array(hull.closest_boundary_point(p).point)
            return math.inf, p + (p - q) / max(float(np.hypot(*(p - q))), 1e-12)
        vis = (nrm @ p - cc >= -1e-12)
        vis = vis | np.roll(vis, 1)
        gap = np.hypot(*(poly - p).T)
        via = np.where(vis & (gap > 1e-9), gap + to_stage[k], np.inf)  # at a vertex: on to the next
        j = int(np.argmin(via))
        if not np.isfinite(via[j]):  # in a sliver of the polygon's corner: to the nearest other vertex
            j = int(np.argmin(np.where(gap > 1e-9, gap, np.inf)))
            return float(gap[j] + to_stage[k][j]) + lane, poly[j]
        return float(via[j]) + lane, poly[j]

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
    optimum = optimal_grasp(cfg.hull, starts.shape[1], cfg.field.dmin, rho)
    load0 = os.getloadavg()
    began = time.process_time()
    rows = []
    for i, s in enumerate(starts):
        straight = float(np.maximum(cfg.hull.distance(s) - rho - tol, 0).max()) / vmax
        ghost = ghost_upper_bound(cfg.hull, s, robot_radius_m=rho, capture_tolerance_m=tol,
                                  centre_spacing_m=spacing, vmax_mps=vmax, lower_s=straight)
        row = {"trial": i, "straight_line_s": straight, "ghost_s": ghost}
        for landing, land in (("ghost", _ghost_landing(cfg, s, ghost)),
                              ("optimum", _optimum_landing(cfg, s, optimum.positions))):
            for lane in ("near", "out"):
                t, dmin_run, bad, q = plan_trial(cfg, s, land, cfg.kinematic.horizon_s, lane_out=lane == "out")
                row[f"{landing}/{lane}"] = {"t_s": t, "q_ratio": q / optimum.q, "min_pair_distance": dmin_run,
                                            "hull_violations": bad}
        rows.append(row)
    cpu = time.process_time() - began
    combos = [k for k in rows[0] if "/" in k]
    straight = np.array([r["straight_line_s"] for r in rows])

    def best(keys: list[str]) -> tuple[np.ndarray, np.ndarray]:
        t = np.array([[r[k]["t_s"] for k in keys] for r in rows])
        q = np.array([[r[k]["q_ratio"] for k in keys] for r in rows])
        pick = np.argmin(np.where(np.isnan(t), np.inf, t), axis=1)
        tt, qq = t[np.arange(len(rows)), pick], q[np.arange(len(rows)), pick]
        return tt, qq

    print(f"{cfg.source}: {len(rows)} trials (of a draw of {args.of or args.trials}), seed {args.seed}, "
          f"spacing floor (centres) {spacing:.3f}")
    for k in combos:
        t = np.array([r[k]["t_s"] for r in rows])
        q = np.array([r[k]["q_ratio"] for r in rows])
        print(f"  {k:15s} t/straight {spread(t / straight):20s} not grasped {int(np.isnan(t).sum()):3d}   "
              f"q/q* {spread(q)}")
    t_any, q_any = best(combos)
    t_q, q_q = best([k for k in combos if k.startswith("optimum")])
    print(f"  best of all       t/straight {spread(t_any / straight):20s} not grasped {int(np.isnan(t_any).sum()):3d}   "
          f"q/q* {spread(q_any)}")
    print(f"  best on q*        t/straight {spread(t_q / straight):20s} not grasped {int(np.isnan(t_q).sum()):3d}   "
          f"q/q* {spread(q_q)}")
    dmins = [r[k]["min_pair_distance"] for r in rows for k in combos if np.isfinite(r[k]["min_pair_distance"])]
    print(f"  min pair distance over every plan {min(dmins):.4f} (floor {spacing:.3f}); hull violations "
          f"{sum(r[k]['hull_violations'] for r in rows for k in combos)}")
    if args.bounds:
        b = [json.loads(x) for x in args.bounds.read_text().splitlines()][: len(rows)]
        t_lb = np.array([r["t_lb_s"] for r in b])
        t_cap = np.array([np.nan if r["t_capture_s"] is None else r["t_capture_s"] for r in b])
        print(f"  t_capture/straight {spread(t_cap / straight)}; best-of-all/T_lb {spread(t_any / t_lb)}; "
              f"t_capture/best-of-all {spread(t_cap / t_any)}; t_capture/best-on-q* {spread(t_cap / t_q)}")
    print(f"  cpu {cpu:.1f} s; load {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} at start, "
          f"{os.getloadavg()[0]:.2f} at end")
    if args.json:
        args.json.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
