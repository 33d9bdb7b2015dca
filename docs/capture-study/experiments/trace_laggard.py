"""Where the last robot of each trial goes (docs/capture.md §5): python trace_laggard.py SCENARIO TRIALS.

At its lane entry (first e < 1.5 lane): robots attached by then, nearest free point (of the attached set then,
arc distance, blocked arcs approximated by arc length) each way, and where it finally landed (arc offset)."""
import sys, numpy as np
from tugswarm.core.swarm import simulate
from tugswarm.core.law_capture import CaptureLaw
from tugswarm.core.law_capture_arcs import arc_coordinates
from recorded import recorded_setup
scen, trials = sys.argv[1], int(sys.argv[2])
cfg, starts, sim = recorded_setup(scen, trials, record_every=4)
law = CaptureLaw()
res = simulate(starts, cfg.hull, cfg.field, law, sim)
hull, par = cfg.hull, cfg.field
c_safe, D, lane, claim = law.spacing(par)
P = hull.perimeter
def arcs(pts):
    pr = hull.closest_boundary_points(pts)
    s, _, _ = arc_coordinates(hull, pr.point, pr.on_edge, pr.index)
    return s, pr.signed_distance - par.robot_radius
bound_ratio = []
for t in range(trials):
    at = res.attach_time_s[t]
    lag = int(np.nanargmax(at)); tg = at[lag]
    pos = res.positions[:, t]  # K,N,2
    s_l, e_l = arcs(pos[:, lag])
    k_in = int(np.argmax(e_l < 1.5 * lane))
    t_in = res.t_s[k_in]
    att_then = np.flatnonzero(at <= t_in)
    sa, _ = arcs(res.final_positions[t][att_then]) if len(att_then) else (np.zeros(0), None)
    # global free points: sample arc
    grid = np.linspace(0, P, 2000, endpoint=False)
    free = np.ones_like(grid, bool)
    for x in sa:  # arc distance approx for blocked (euclid on polygon approximated by arc)
        d = np.abs((grid - x + P / 2) % P - P / 2)
        free &= d >= D
    rel = (grid - s_l[k_in] + P / 2) % P - P / 2
    ccw = rel[(rel >= 0) & free].min() if (free & (rel >= 0)).any() else np.inf
    cw = -rel[(rel < 0) & free].max() if (free & (rel < 0)).any() else np.inf
    sfin, _ = arcs(res.final_positions[t][lag:lag + 1])
    land = ((sfin[0] - s_l[k_in] + P / 2) % P - P / 2)
    path = np.sum(np.hypot(*np.diff(pos[:, lag], axis=0).T))
    sweep = '-' if lag % 2 else '+'
    print(f"trial {t:2d} lag {lag} sweep {sweep} t_in {t_in:5.1f} t_grasp {tg:5.1f} att_then {len(att_then)} "
          f"free ccw {ccw:5.2f} cw {cw:5.2f} landed at {land:+6.2f} path {path:5.1f} straight {np.hypot(*(starts[t,lag])) :.1f}")
