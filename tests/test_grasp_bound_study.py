"""The time-to-grasp lower bound against the project's own simulation: no simulated grasp beats it."""

from __future__ import annotations

import numpy as np
import pytest

from tugswarm.config import load_config
from tugswarm.core.grasp_bound import time_lower_bound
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
