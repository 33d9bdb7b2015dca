"""The batched kinematic simulation: descent, capture, the no-tunnelling rule, limits, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from tugswarm.core.field import FieldParams
from tugswarm.core.geometry import Hull
from tugswarm.core.laws import PaperLaw
from tugswarm.core.swarm import SwarmParams, pair_distances, random_starts, simulate

HULL = Hull.rectangle(2.0, 1.0)
PARAMS = FieldParams(ds=1.0, dmin=0.25, nu=10.0, kappa=2.0, k=0.1, workspace_radius=6.0)


def _params(**changes: float) -> FieldParams:
    values = dict(ds=1.0, dmin=0.25, nu=10.0, kappa=2.0, k=0.1, workspace_radius=6.0, robot_radius=0.0)
    values.update(changes)
    return FieldParams(**values)


def test_sum_phi_decreases_every_step_without_capture() -> None:
    # three robots, pairs in range of each other, none reaching the hull within the horizon
    start = np.array([[0.0, 2.4], [0.6, 2.6], [-0.5, 2.9]])
    sim = SwarmParams(dt_s=0.05, horizon_s=10.0, capture_tolerance_m=1e-6)
    res = simulate(start, HULL, PARAMS, PaperLaw(), sim)
    assert res.attached_count[-1, 0] == 0
    phi = res.phi_sum[:, 0]
    assert len(phi) == 201
    assert np.all(np.diff(phi) <= 1e-12 * phi[:-1])
    assert phi[-1] < 0.9 * phi[0]


def test_capture_attaches_and_holds() -> None:
    start = np.array([[0.0, 0.8], [0.0, -2.5]])
    sim = SwarmParams(dt_s=0.05, horizon_s=15.0, capture_tolerance_m=0.02, record_positions=True)
    res = simulate(start, HULL, _params(k=1.0), PaperLaw(), sim)
    assert res.attached[0, 0]
    t_attach = res.attach_time_s[0, 0]
    assert 0 < t_attach < 15
    after = res.t_s >= t_attach
    held = res.positions[after, 0, 0]
    np.testing.assert_array_equal(held, np.broadcast_to(held[0], held.shape))
    assert 0 < HULL.distance(held[0]) <= 0.02
    assert res.attached_count[-1, 0] == res.attached[0].sum()
    if res.attached[0].all():
        assert res.time_to_grasp_s[0] == pytest.approx(np.nanmax(res.attach_time_s[0]))
    # q (eq. 7) counts exactly the attached robots
    final = res.final_positions[0]
    assert res.q[-1, 0] == pytest.approx(np.hypot(*final[res.attached[0]].T).sum())


def test_time_to_grasp_when_every_robot_attaches() -> None:
    start = np.array([[0.0, 0.9], [0.0, -0.9]])
    res = simulate(start, HULL, _params(k=1.0), PaperLaw(), SwarmParams(dt_s=0.05, horizon_s=20.0))
    assert res.attached[0].all()
    assert res.time_to_grasp_s[0] == pytest.approx(res.attach_time_s[0].max())
    assert res.steps * 0.05 == pytest.approx(res.time_to_grasp_s[0])  # stopped once grasped


@pytest.mark.parametrize("rho", [0.0, 0.1])
def test_no_tunnelling_under_a_huge_gain(rho: float) -> None:
    """k = 1e6: a plain Euler step would jump across robots, the hull and the wall; the step rule holds."""
    params = _params(k=1e6, robot_radius=rho)
    start = np.array([[0.0, 0.75], [0.3, 0.95], [-0.3, 1.3], [1.6, 0.0], [0.0, -5.3], [4.0, 3.6]])
    law = PaperLaw()
    naive = law.velocities(start, np.zeros(len(start), bool), HULL, params) * 0.05
    clearance = HULL.distance(start) - rho
    assert np.any(np.hypot(*naive.T) > clearance)  # without the rule some robot would overshoot
    sim = SwarmParams(dt_s=0.05, horizon_s=5.0, capture_tolerance_m=1e-3, record_positions=True)
    res = simulate(start, HULL, params, law, sim)
    assert res.collisions[0] == 0
    assert res.run_min_pair_distance[0] > 2 * rho
    pos = res.positions[:, 0]
    sd = HULL.signed_distance(pos.reshape(-1, 2)) - rho
    assert sd.min() > 0
    assert (np.hypot(pos[..., 0], pos[..., 1]) + rho).max() < params.workspace_radius
    assert np.all(np.isfinite(pos))


def test_speed_limit_is_honoured_and_binding() -> None:
    start = np.array([[0.0, 3.0], [2.5, 1.0], [-2.0, -2.0]])
    for sim_limit, robot_limits in ((0.05, None), (None, np.array([0.05, 0.02, 0.08]))):
        sim = SwarmParams(dt_s=0.05, horizon_s=4.0, speed_limit_mps=sim_limit, record_positions=True)
        res = simulate(start, HULL, _params(k=1.0), PaperLaw(), sim, speed_limit_mps=robot_limits)
        step = np.hypot(*np.diff(res.positions[:, 0], axis=0).transpose(2, 0, 1))
        limit = np.full(3, sim_limit) if robot_limits is None else robot_limits
        assert np.all(step <= limit * 0.05 * (1 + 1e-12))
        assert np.all(step.max(axis=0) >= limit * 0.05 * (1 - 1e-9))


def test_trials_in_a_batch_never_interact() -> None:
    rng = np.random.default_rng(11)
    starts = random_starts(rng, 4, 6, HULL, PARAMS, radii_m=(1.0, 2.0))
    sim = SwarmParams(dt_s=0.05, horizon_s=6.0, record_every=10)
    batch = simulate(starts, HULL, PARAMS, PaperLaw(), sim)
    for t in range(4):
        alone = simulate(starts[t], HULL, PARAMS, PaperLaw(), sim)
        np.testing.assert_allclose(batch.final_positions[t], alone.final_positions[0], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(batch.attached[t], alone.attached[0])
        np.testing.assert_allclose(batch.phi_sum[:, t], alone.phi_sum[:, 0], rtol=1e-12)


def test_same_seed_same_run() -> None:
    a = random_starts(np.random.default_rng(7), 3, 5, HULL, PARAMS)
    b = random_starts(np.random.default_rng(7), 3, 5, HULL, PARAMS)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, random_starts(np.random.default_rng(8), 3, 5, HULL, PARAMS))
    sim = SwarmParams(dt_s=0.05, horizon_s=5.0)
    r1 = simulate(a, HULL, PARAMS, PaperLaw(), sim)
    r2 = simulate(b, HULL, PARAMS, PaperLaw(), sim)
    np.testing.assert_array_equal(r1.final_positions, r2.final_positions)
    np.testing.assert_array_equal(r1.phi_sum, r2.phi_sum)


def test_random_starts_respect_the_region_and_spacing() -> None:
    params = _params(robot_radius=0.05)
    starts = random_starts(np.random.default_rng(2), 50, 10, HULL, params, (0.5, 0.0), (1.0, 2.5), 0.3)
    r = np.hypot(starts[..., 0] - 0.5, starts[..., 1])
    assert r.min() >= 1.0 and r.max() <= 2.5
    assert pair_distances(starts).min() >= 0.3 + 0.1
    assert (HULL.signed_distance(starts.reshape(-1, 2)) - 0.05).min() >= 0.3
    with pytest.raises(ValueError, match="radii_m"):
        random_starts(np.random.default_rng(2), 2, 40, HULL, params, (3.0, 3.0), (0.0, 0.3), max_draws=50)


def test_invalid_start_and_settings_name_the_parameter() -> None:
    with pytest.raises(ValueError, match="start_positions"):
        simulate(np.array([[0.0, 0.2], [0.0, 2.0]]), HULL, PARAMS, PaperLaw(), SwarmParams())
    with pytest.raises(ValueError, match="step_fraction"):
        SwarmParams(step_fraction=0.5)
    with pytest.raises(ValueError, match="dt_s"):
        SwarmParams(dt_s=0.0)


def test_min_pair_distance_and_records() -> None:
    start = np.array([[0.0, 2.0], [0.3, 2.0], [0.0, -2.0]])
    res = simulate(start, HULL, PARAMS, PaperLaw(), SwarmParams(dt_s=0.05, horizon_s=2.0, record_every=5))
    assert res.t_s[0] == 0.0 and res.t_s[-1] == pytest.approx(2.0)
    assert res.min_pair_distance[0, 0] == pytest.approx(0.3)
    assert res.run_min_pair_distance[0] <= res.min_pair_distance[:, 0].min()
    rbar = HULL.closest_boundary_points(start).point
    assert res.q_smooth[0, 0] == pytest.approx(np.hypot(*rbar.T).sum())
    assert res.q[0, 0] == 0.0
