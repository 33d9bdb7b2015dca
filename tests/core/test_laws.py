"""Control laws: the paper law against the one-robot field, saturation, grouping, the registry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tugswarm.core.field import FieldParams, potential, potential_batch
from tugswarm.core.geometry import Hull
from tugswarm.core.laws import LAWS, ControlLaw, PaperLaw, grouped_potential, make_law, register_law, saturate

HULL = Hull.rectangle(2.0, 1.0)
PARAMS = FieldParams(ds=1.0, dmin=0.25, nu=10.0, kappa=2.0, k=0.1, workspace_radius=6.0)
DISCS = FieldParams(ds=1.0, dmin=0.2, nu=50.0, kappa=3.0, k=0.3, workspace_radius=6.0, robot_radius=0.1)


def _free_positions(rng: np.random.Generator, n: int, lo: float = 0.6, hi: float = 3.0) -> np.ndarray:
    r = rng.uniform(lo, hi, n) + 0.6
    a = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack((r * np.cos(a), r * np.sin(a)))


def test_paper_law_is_minus_k_grad_phi_of_each_robot() -> None:
    rng = np.random.default_rng(3)
    pos = _free_positions(rng, 12)
    attached = np.zeros(12, dtype=bool)
    attached[[2, 7]] = True
    vel = PaperLaw().velocities(pos, attached, HULL, PARAMS)
    for i in range(12):
        _, grad = potential(pos[i], np.delete(pos, i, axis=0), HULL, PARAMS)
        expected = np.zeros(2) if attached[i] else -PARAMS.k * grad
        np.testing.assert_allclose(vel[i], expected, rtol=0, atol=1e-12)


def test_paper_law_speed_limit_keeps_direction() -> None:
    rng = np.random.default_rng(4)
    pos = _free_positions(rng, 8)
    free = PaperLaw().velocities(pos, np.zeros(8, bool), HULL, PARAMS)
    limit = 0.5 * np.hypot(*free.T).max()
    capped = PaperLaw(speed_limit_mps=limit).velocities(pos, np.zeros(8, bool), HULL, PARAMS)
    speed = np.hypot(*capped.T)
    assert speed.max() == pytest.approx(limit)
    slow = np.hypot(*free.T) <= limit
    np.testing.assert_array_equal(capped[slow], free[slow])
    cross = free[:, 0] * capped[:, 1] - free[:, 1] * capped[:, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-15)
    assert np.all((free * capped).sum(axis=1) >= 0)


def test_saturate_per_robot_limits_and_none() -> None:
    v = np.array([[3.0, 4.0], [0.3, 0.4], [0.0, 0.0]])
    np.testing.assert_allclose(saturate(v, [1.0, 1.0, 1.0]), [[0.6, 0.8], [0.3, 0.4], [0, 0]])
    np.testing.assert_allclose(saturate(v, [10.0, 0.25, 1.0]), [[3, 4], [0.15, 0.2], [0, 0]])
    assert saturate(v, None) is v


@settings(derandomize=True, max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), groups=st.integers(1, 5), per=st.integers(1, 9),
       discs=st.booleans())
def test_grouped_potential_equals_reference_per_group(seed: int, groups: int, per: int, discs: bool) -> None:
    """Trials flattened into one call give each trial exactly what potential_batch gives it alone."""
    params = DISCS if discs else PARAMS
    rng = np.random.default_rng(seed)
    # every group occupies the same region, so robots of different groups overlap in space
    pos = np.concatenate([_free_positions(rng, per, 0.3, 1.5) for _ in range(groups)])
    gid = np.repeat(np.arange(groups), per)
    phi, grad = grouped_potential(pos, HULL, params, gid)
    for g in range(groups):
        ref_phi, ref_grad = potential_batch(pos[gid == g], HULL, params)
        np.testing.assert_allclose(phi[gid == g], ref_phi, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(grad[gid == g], ref_grad, rtol=1e-12, atol=1e-12)


def test_grouped_potential_handles_collision_states_like_the_reference() -> None:
    pos = np.array([[1.5, 0.0], [1.5, 0.0], [0.0, 1.2], [1.5, 0.0]])  # a coincident pair in group 0
    gid = np.array([0, 0, 0, 1])
    phi, grad = grouped_potential(pos, HULL, PARAMS, gid)
    ref_phi, ref_grad = potential_batch(pos[:3], HULL, PARAMS)
    np.testing.assert_array_equal(phi[:3], ref_phi)
    np.testing.assert_array_equal(grad[:3], ref_grad)
    alone = potential_batch(pos[3:], HULL, PARAMS)
    np.testing.assert_array_equal(grad[3:], alone[1])


def test_groups_none_is_the_reference() -> None:
    pos = _free_positions(np.random.default_rng(5), 6)
    phi, grad = grouped_potential(pos, HULL, PARAMS)
    ref = potential_batch(pos, HULL, PARAMS)
    np.testing.assert_array_equal(phi, ref[0])
    np.testing.assert_array_equal(grad, ref[1])


def test_registry_builds_laws_by_name() -> None:
    law = make_law("paper")
    assert isinstance(law, ControlLaw)
    assert law.name == "paper"
    assert make_law("paper", speed_limit_mps=0.2).speed_limit_mps == 0.2
    with pytest.raises(ValueError, match="law: unknown law 'nope'"):
        make_law("nope")
    with pytest.raises(ValueError, match="name: law 'paper' is already registered"):
        register_law("paper", PaperLaw)


def test_register_law_adds_a_selectable_law(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(LAWS, "paper-slow", lambda: PaperLaw(speed_limit_mps=0.01, name="paper-slow"))
    assert make_law("paper-slow").name == "paper-slow"


def test_bad_speed_limit_names_the_parameter() -> None:
    with pytest.raises(ValueError, match="speed_limit_mps"):
        PaperLaw(speed_limit_mps=0.0)
