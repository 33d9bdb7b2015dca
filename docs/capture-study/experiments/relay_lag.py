"""How the relay's delay costs time (docs/capture.md §5.2): python relay_lag.py SCENARIO TRIALS PERIOD_S DELAY_S [OPTIONS]

The capture law as configured plus OPTIONS (JSON law options, default {"relay": true}; the table of §5.2 was
measured at 8e71582, before relay_hop, so '{"relay": true, "relay_hop": false}' reproduces it), seed 1, the scenario config's own settings, except that the
announcements are made every PERIOD_S and heard DELAY_S later (SwarmParams.announce_period_s /
announce_delay_s; the study's defaults 0.1 / 0.1 are a daemon's state period; at least one step). Prints
capture rate, collision trials, min clearance, t/bound median [q10, q90], q/q* median, q10, min."""
import dataclasses, json, sys, time
from tugswarm.config import load_config
from tugswarm.study import law_row, start_positions, swarm_params
from tugswarm.core.grasp import optimal_grasp
scen, trials, period, delay = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
cfg = load_config(f"configs/scenarios/{scen}.toml")
starts = start_positions(cfg, trials, 1)
sim = dataclasses.replace(swarm_params(cfg), announce_period_s=period, announce_delay_s=delay)
q_opt = optimal_grasp(cfg.hull, starts.shape[1], cfg.field.dmin, cfg.field.robot_radius).q
law = dataclasses.replace(cfg.controller.build_law(), **json.loads(sys.argv[5] if len(sys.argv) > 5 else '{"relay": true}'))
t0 = time.process_time()
row = law_row("capture", law, starts, cfg, q_opt, sim)
tb, q = row.get("time_to_grasp_over_bound") or {}, row.get("q_ratio") or {}
print(f"{scen:9s} period {period:g} delay {delay:g} relay {law.relay} cap {row['capture_rate']:.4f} coll {row['collisions']} "
      f"clr {row['min_pair_clearance']:.3f} t/b {tb.get('median', 0):.2f} [{tb.get('q10', 0):.2f}, {tb.get('q90', 0):.2f}] "
      f"q {q.get('median'):.3f} q10 {q.get('q10'):.3f} min {q.get('min'):.3f} cpu {time.process_time() - t0:.0f}", flush=True)
