"""Per-trial t / bound and a bootstrap 95 % interval of the median (2000 resamples), paired between laws:
    python bootstrap_median.py SCENARIO TRIALS SEED JSON [JSON ...]  (the first JSON is the reference)."""
import sys, json, numpy as np
from tugswarm.config import load_config
from tugswarm.study import start_positions, swarm_params
from tugswarm.core.swarm import simulate
from tugswarm.core.law_capture import CaptureLaw
scen, trials, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
cfg = load_config(f"configs/scenarios/{scen}.toml")
starts = start_positions(cfg, trials, seed)
sim = swarm_params(cfg)
dist = cfg.hull.distance(starts.reshape(-1, 2)).reshape(starts.shape[:2]) - cfg.field.robot_radius
bound = np.maximum(dist - sim.capture_tolerance_m, 0.0).max(axis=1) / sim.speed_limit_mps
out = {}
for spec in sys.argv[4:]:
    res = simulate(starts, cfg.hull, cfg.field, CaptureLaw(**json.loads(spec)), sim)
    out[spec] = res.time_to_grasp_s / bound
rng = np.random.default_rng(0)
idx = rng.integers(0, trials, size=(2000, trials))
for k, v in out.items():
    med = np.median(v); b = np.median(v[idx], axis=1)
    print(f"{k:45s} median {med:.3f}  95% CI [{np.quantile(b, 0.025):.3f}, {np.quantile(b, 0.975):.3f}]  P(median>2) {np.mean(b > 2):.2f}")
keys = list(out)
for k in keys[1:]:
    d = np.median(out[k][idx], axis=1) - np.median(out[keys[0]][idx], axis=1)
    print(f"paired: median({k}) - median({keys[0]}): {np.median(out[k]) - np.median(out[keys[0]]):+.3f}  95% CI [{np.quantile(d, 0.025):+.3f}, {np.quantile(d, 0.975):+.3f}]")
