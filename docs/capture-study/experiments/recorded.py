"""The shared set-up of the trajectory experiments (trace_laggard.py, last_robot_path.py, trace_turns.py): a
scenario's config, its seeded starts and its simulation settings with positions recorded."""
import dataclasses
from tugswarm.config import load_config
from tugswarm.study import start_positions, swarm_params


def recorded_setup(scenario, trials, record_every=1, seed=1):
    """``(cfg, starts, sim)`` for ``configs/scenarios/<scenario>.toml``: ``trials`` starts of ``seed``, and the
    config's simulation settings keeping the positions every ``record_every`` steps."""
    cfg = load_config(f"configs/scenarios/{scenario}.toml")
    sim = dataclasses.replace(swarm_params(cfg), record_every=record_every, record_positions=True)
    return cfg, start_positions(cfg, trials, seed), sim
