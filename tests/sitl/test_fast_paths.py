"""The SITL's performance fast paths compute what the reference code computes."""

from __future__ import annotations

import numpy as np
import pytest

from sitl.dynamics import TugModelParams, rk4_tugs
from sitl.tug_rk4 import TugRk4

P = TugModelParams()


def _random_state(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.vstack([rng.uniform(-5, 5, (2, n)), rng.uniform(-4, 4, (1, n)), rng.normal(0, 0.6, (3, n))])


@pytest.mark.parametrize("n", [1, 3, 20, 150])
@pytest.mark.parametrize("current", [(0.0, 0.0), (0.2, -0.15), (0.0, 0.1)])
def test_tug_rk4_matches_the_reference_rk4(n, current):
    rng = np.random.default_rng(n)
    rk4 = TugRk4(P, n)
    cur = np.array(current)
    for dt in (0.01, 0.01, 0.02, 0.005):  # the weights follow a change of dt
        s, tau = _random_state(rng, n), rng.normal(0, 1.5, (3, n))
        got, want = rk4.step(s, tau, cur, dt), rk4_tugs(s, tau, cur, dt, P)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_tug_rk4_trajectory_matches_the_reference_over_many_steps():
    rng = np.random.default_rng(3)
    p = TugModelParams.froude_scaled_otter(0.8, thrust_scale=0.5)
    n = 4
    s_ref = s_fast = _random_state(rng, n)
    rk4 = TugRk4(p, n)
    cur = np.array([0.05, 0.02])
    for _ in range(500):
        tau = rng.normal(0, 1.0, (3, n))
        s_ref, s_fast = rk4_tugs(s_ref, tau, cur, 0.01, p), rk4.step(s_fast, tau, cur, 0.01)
    np.testing.assert_allclose(s_fast, s_ref, rtol=0, atol=1e-10)


def test_ahrs_heading_is_the_frames_conversion():
    import math

    from sitl.ahrs import Ahrs
    from tugswarm.core.frames import wrap_pi, yaw_to_compass

    rng = np.random.default_rng(5)
    for yaw in list(rng.uniform(-12.0, 12.0, 300)) + [0.0, math.pi, -math.pi, math.pi / 2, -math.pi / 2, 1e-17]:
        ahrs = Ahrs()
        ahrs.update_compass(0.0, float(yaw), 0.0)
        ahrs.update_gps(0.0, 1.0, 2.0, 0.1, 0.2, 0.02)
        nav = ahrs.nav(0.0)
        assert nav.yaw_rad == wrap_pi(yaw_to_compass(wrap_pi(float(yaw))))
        assert (nav.north_m, nav.east_m, nav.vel_n_mps, nav.vel_e_mps) == (2.0, 1.0, 0.2, 0.1)


@pytest.mark.parametrize("module", ["tug_rk4", "mavfast"])
def test_fast_path_modules_are_pure(module):
    import ast
    from pathlib import Path

    impure = {"socket", "asyncio", "threading", "multiprocessing", "subprocess", "selectors", "zenoh", "time",
              "random", "logging", "signal", "datetime"}
    tree = ast.parse((Path(__file__).resolve().parents[2] / "sitl" / f"{module}.py").read_text())
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module]
    assert [n for n in names if n.split(".")[0] in impure] == []
