"""Screen capture-law variants (docs/capture.md §5): python screen.py SCENARIO TRIALS [JSON law options] [SEED] [i,j,...]

Run from the repository root with PYTHONPATH = the tree to test (for the options a session's variants patch
adds, a tree with that patch applied: capture6-variants.diff, session7-variants.diff, session8-variants.diff).
Seed 1 unless SEED; with trial indices, only those of the TRIALS drawn. The scenario config's own settings;
prints capture rate, collision trials, min clearance, t/bound median [q10, q90] and q/q* median, q10, min, and
the free robots per trial when some are left."""
import json, sys, time
import numpy as np
from tugswarm.config import load_config
from tugswarm.study import start_positions, swarm_params, summarise
from tugswarm.core.grasp import optimal_grasp
from tugswarm.core.swarm import simulate
from tugswarm.core.law_capture import CaptureLaw
scen, trials = sys.argv[1], int(sys.argv[2])
opts = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}
path = f"configs/scenarios/{scen}.toml" if scen != "fig6" else "configs/fig6.toml"
cfg = load_config(path)
seed = int(sys.argv[4]) if len(sys.argv) > 4 else 1
starts = start_positions(cfg, trials, seed)
if len(sys.argv) > 5:
    starts = starts[[int(i) for i in sys.argv[5].split(",")]]
sim = swarm_params(cfg)
q_opt = optimal_grasp(cfg.hull, starts.shape[1], cfg.field.dmin, cfg.field.robot_radius).q
law = CaptureLaw(**opts)
t0 = time.process_time()
res = simulate(starts, cfg.hull, cfg.field, law, sim)
tr, rb = res.attached.shape
groups = np.repeat(np.arange(tr), rb) if tr > 1 else None
fv = law.velocities(res.final_positions.reshape(-1, 2), res.attached.reshape(-1), cfg.hull, cfg.field, groups)
row = summarise("capture", res, starts, cfg, q_opt, sim, fv.reshape(tr, rb, 2))
tb = {k: (v if v is not None else float('nan')) for k, v in (row.get('time_to_grasp_over_bound') or {}).items()}
q = row.get("q_ratio") or {}
print(f"{scen:9s} s{seed} {json.dumps(opts):40s} cap {row['capture_rate']:.5f} coll {row['collisions']} "
      f"clr {row.get('min_pair_clearance'):.3f} t/b {tb.get('median',0):.2f} [{tb.get('q10',0):.2f},{tb.get('q90',0):.2f}] q {q.get('median'):.3f} q10 {q.get('q10'):.3f} min {q.get('min'):.3f} cpu {time.process_time()-t0:.0f}", flush=True)
if row["capture_rate"] < 1:
    print("  free robots per trial:", (~res.attached).sum(axis=1).tolist())
