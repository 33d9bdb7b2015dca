"""Where the last robot's time goes (docs/capture.md §5.7): python last_robot_path.py SCENARIO TRIALS.

Run from the repository root with PYTHONPATH = the tree to test. Seed 1, the default capture law, positions
recorded every step. Per trial, for the robot that attaches last: the straight-line bound B, its attach time T,
its own straight-line time, the time above 1.5 lane heights, within them down to the claim height, and below;
its path length over vmax; its rank by distance (0 = the farthest). Then the arc it travels along the hull
while within 1.5 lane heights, gross and net (medians)."""
import sys, numpy as np
from tugswarm.core.swarm import simulate
from tugswarm.core.law_capture import CaptureLaw
from recorded import recorded_setup
scen, trials = sys.argv[1], int(sys.argv[2])
cfg, starts, sim = recorded_setup(scen, trials)
law = CaptureLaw()
res = simulate(starts, cfg.hull, cfg.field, law, sim)
hull, par = cfg.hull, cfg.field
c_safe, D, lane, claim = law.spacing(par)
vmax = sim.speed_limit_mps; dt = sim.dt_s
print("lane", lane, "claim", claim, "vmax", vmax, "dt", dt, "perimeter", hull.perimeter)
rows = []
for t in range(trials):
    at = res.attach_time_s[t]
    d0 = np.maximum(hull.signed_distance(starts[t]) - par.robot_radius - sim.capture_tolerance_m, 0)
    B = d0.max() / vmax
    lag = int(np.nanargmax(at)); T = at[lag]
    pos = res.positions[:, t, lag]  # K,2
    e = hull.signed_distance(pos) - par.robot_radius
    K = int(round(T / dt))
    e = e[:K]
    above = (e > 1.5 * lane).sum() * dt
    inlane = ((e <= 1.5 * lane) & (e >= claim)).sum() * dt
    below = (e < claim).sum() * dt
    path = np.hypot(*np.diff(pos[:K+1], axis=0).T).sum()
    rank = int((d0 > d0[lag]).sum())  # 0 = the farthest robot
    rows.append((T / B, B, T, d0[lag] / vmax, above, inlane, below, path / vmax, rank))
    
a = np.array(rows)
print("median t/B %.2f  B %.1f  T %.1f  own straight %.1f  above %.1f  lane %.1f  below %.1f  path/vmax %.1f  rank(median) %d" % tuple(np.median(a, axis=0)))
print("farthest is last in", (a[:, 8] == 0).mean())
for r in rows[:12]:
    print("t/B %.2f B %.1f T %.1f own %.1f above %.1f lane %.1f below %.1f path %.1f rank %d" % r)

from tugswarm.core.law_capture_arcs import arc_coordinates
P = hull.perimeter
gross_l, net_l, entry_gap = [], [], []
for t in range(trials):
    at = res.attach_time_s[t]
    lag = int(np.nanargmax(at)); T = at[lag]; K = int(round(T / dt))
    pos = res.positions[:K+1, t, lag]
    pr = hull.closest_boundary_points(pos)
    s, _, _ = arc_coordinates(hull, pr.point, pr.on_edge, pr.index)
    e = pr.signed_distance - par.robot_radius
    ds_ = np.diff(s); ds_ = (ds_ + P / 2) % P - P / 2
    inl = e[1:] <= 1.5 * lane
    gross = np.abs(ds_[inl]).sum(); net = abs(ds_[inl].sum())
    gross_l.append(gross); net_l.append(net)
print("last robot in lane: arc gross median %.2f m, net %.2f m, wrong-way share %.2f" % (np.median(gross_l), np.median(net_l), np.median((np.array(gross_l)-np.array(net_l))/2/np.maximum(gross_l,1e-9))))
