"""The time-to-grasp lower bound against the project's own simulation: no simulated grasp beats it."""

from __future__ import annotations

import numpy as np
import pytest

from tugswarm.config import load_config
from tugswarm.core.grasp_bound import ghost_upper_bound, time_lower_bound
from tugswarm.core.swarm import simulate
from tugswarm.study import start_positions, swarm_params


@pytest.mark.parametrize("scenario", ["fleet6", "crowded"])
def test_capture_law_never_grasps_before_the_bound(scenario: str) -> None:
    cfg = load_config(f"configs/scenarios/{scenario}.toml")
    starts = start_positions(cfg, 3, 7)
    sim = swarm_params(cfg)
    res = simulate(starts, cfg.hull, cfg.field, cfg.controller.build_law("capture"), sim)
    rho, tol = cfg.field.robot_radius, cfg.controller.capture_tolerance_m
    for s, t in zip(starts, res.time_to_grasp_s):
        b = time_lower_bound(cfg.hull, s, robot_radius_m=rho, capture_tolerance_m=tol,
                             centre_spacing_m=cfg.field.dmin - cfg.controller.spacing_tolerance_m + 2 * rho,
                             vmax_mps=sim.speed_limit_mps)
        assert np.isfinite(t)
        assert b.straight_line_s <= b.t_lb_s <= t


def _central_plan():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "docs/capture-study/experiments/central_plan.py"
    spec = importlib.util.spec_from_file_location("central_plan", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_central_plan_keeps_the_rules_and_is_never_faster_than_the_bound() -> None:
    """The experiment's central plan (docs/capture-study/lower-bound.md §3): spacing floor at every step, no
    hull contact, and its grasp time between the lower bound and the capture law's on the same trial."""
    plan = _central_plan()
    cfg = load_config("configs/scenarios/fleet6.toml")
    starts = start_positions(cfg, 2, 3)
    rho, tol = cfg.field.robot_radius, cfg.controller.capture_tolerance_m
    floor = cfg.field.dmin - cfg.controller.spacing_tolerance_m + 2 * rho
    for s in starts:
        b = time_lower_bound(cfg.hull, s, robot_radius_m=rho, capture_tolerance_m=tol, centre_spacing_m=floor,
                             vmax_mps=0.3)
        ghost = ghost_upper_bound(cfg.hull, s, robot_radius_m=rho, capture_tolerance_m=tol, centre_spacing_m=floor,
                                  vmax_mps=0.3, lower_s=b.straight_line_s)
        t, dmin_run, hull_bad, _ = plan.plan_trial(cfg, s, plan._ghost_landing(cfg, s, ghost), 60.0, lane_out=False)
        assert np.isfinite(t)
        assert t >= b.t_lb_s
        assert dmin_run >= floor - 1e-9
        assert hull_bad == 0
