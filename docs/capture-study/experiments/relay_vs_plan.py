"""The capture law with its relay on (docs/capture.md §5.2; off by default) against the central plan on q*.

    python docs/capture-study/experiments/relay_vs_plan.py SCENARIO TRIALS

Needs /tmp/bound6/SCENARIO.plan.jsonl from ``central_plan.py SCENARIO TRIALS --of TRIALS --json ...`` (the same
draw: seed 1, TRIALS). Prints median [q10, q90] of t / straight-line bound and t / (plan on q*) per trial.
"""
import dataclasses, json, sys, time, os, numpy as np
from pathlib import Path
from tugswarm.config import load_config
from tugswarm.study import start_positions, swarm_params
from tugswarm.core.swarm import simulate
sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling script lower_bound.py
from lower_bound import spread  # noqa: E402
s, n = sys.argv[1], int(sys.argv[2])
cfg = load_config(f"configs/scenarios/{s}.toml")
st = start_positions(cfg, n, 1)
law = dataclasses.replace(cfg.controller.build_law("capture"), relay=True)
t0 = time.process_time()
res = simulate(st, cfg.hull, cfg.field, law, swarm_params(cfg))
p = [json.loads(l) for l in open(os.environ.get("PLAN_DIR", "/tmp/bound6") + f"/{s}.plan.jsonl")]
keys = [k for k in p[0] if k.startswith("optimum/")]
tq = np.array([min([r[k]["t_s"] for k in keys if r[k]["t_s"] == r[k]["t_s"]] or [np.inf]) for r in p])
sl = np.array([r["straight_line_s"] for r in p])
t = res.time_to_grasp_s[: len(p)]
print(f"{s} relay=True, {n} trials seed 1: t/straight {spread(t / sl)}; t/plan-on-q* {spread(np.where(np.isfinite(tq), t / tq, np.nan))}; "
      f"never grasped {int(np.isnan(res.time_to_grasp_s).sum())}; collisions {int((res.collisions > 0).sum())}; "
      f"cpu {time.process_time() - t0:.0f} s; load {os.getloadavg()[0]:.2f}")
