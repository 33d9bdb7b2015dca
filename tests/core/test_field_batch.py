"""The batch field's neighbour search and Verlet evaluator (core/field_pairs.py, field_batch.py).

The search must return exactly the pairs a brute-force loop over all pairs finds with the same
arithmetic (grid path, KD-tree for small N and as the fallback for sparse swarms), and
:class:`BatchField` must equal :func:`potential_batch` bit for bit at every step of a simulation.
Agreement of the batch with the one-robot field is tested in test_field_potential.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tugswarm.core import field_pairs
from tugswarm.core.field_batch import BatchField, neighbour_pairs, potential_batch
from tugswarm.field import FieldParams, Hull, potential

HULL = Hull.rectangle(2.0, 1.0)


def _params(rho: float = 0.0, ds: float = 1.0, radius: float = 50.0) -> FieldParams:
    return FieldParams(ds, 0.25 * ds, 10.0, 2.0, 0.1, radius, robot_radius=rho)


def _brute_pairs(pos: np.ndarray, params: FieldParams) -> tuple[np.ndarray, ...]:
    """Every pair i < j tested with the one-robot path's arithmetic, in (i, j) order."""
    n = len(pos)
    i, j = np.triu_indices(n, 1)
    x, y = pos[:, 0], pos[:, 1]
    dx = x[i] - x[j]
    dy = y[i] - y[j]
    dist = np.sqrt(dx * dx + dy * dy)
    keep = dist - 2.0 * params.robot_radius < params.ds
    return i[keep].astype(np.int64), j[keep].astype(np.int64), dx[keep], dy[keep], dist[keep]


def _assert_same_pairs(got: tuple[np.ndarray, ...], want: tuple[np.ndarray, ...]) -> None:
    for g, w in zip(got, want, strict=True):
        assert g.dtype == w.dtype
        assert np.array_equal(g, w)


def _layout(kind: str, n: int, rng: np.random.Generator, ds: float) -> np.ndarray:
    if kind == "uniform":  # ~6 neighbours each
        side = np.sqrt(n * np.pi * ds * ds / 6.0)
        return rng.uniform(-side / 2, side / 2, size=(n, 2))
    if kind == "clump":  # everyone within one cell: every pair is in range
        return rng.uniform(0.0, 0.3 * ds, size=(n, 2))
    if kind == "grid":  # lattice at exactly ds spacing: pairs sit on the cut-off
        k = int(np.ceil(np.sqrt(n)))
        g = np.stack(np.meshgrid(np.arange(k), np.arange(k)), axis=-1).reshape(-1, 2)
        return g[:n] * ds
    if kind == "line":  # a one-cell-high strip
        return np.column_stack((rng.uniform(0.0, n * ds / 4, n), np.full(n, 3.0)))
    if kind == "far":  # a cluster 1e5 m from the origin (coordinates much larger than cells)
        return 1e5 + rng.uniform(0.0, 4.0 * ds, size=(n, 2))
    if kind == "isolated":  # a lattice at 3 ds: the grid path with no pair at all
        k = int(np.ceil(np.sqrt(n)))
        g = np.stack(np.meshgrid(np.arange(k), np.arange(k)), axis=-1).reshape(-1, 2)
        return g[:n] * 3.0 * ds
    if kind == "sparse":  # a huge area: the grid would be mostly empty, the KD-tree takes over
        pts = rng.uniform(-1e4, 1e4, size=(n, 2))
        if n:
            pts[: n // 2] = pts[0] + rng.uniform(-ds, ds, size=(n // 2, 2))
        return pts
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["uniform", "clump", "grid", "line", "far", "isolated", "sparse"])
@pytest.mark.parametrize("n", [0, 1, 2, 64, 599, 600, 1500])
def test_search_finds_exactly_the_brute_force_pairs(kind: str, n: int) -> None:
    rng = np.random.default_rng(n * 7 + len(kind))
    if kind == "clump":
        n = min(n, 700)  # every pair is in range: keep the output (and the brute force) small
    for params in (_params(), _params(rho=0.1, ds=0.6)):
        pos = _layout(kind, n, rng, params.neighbour_range)
        _assert_same_pairs(neighbour_pairs(pos, params), _brute_pairs(pos, params))


def test_pairs_on_the_cut_off_follow_the_one_robot_arithmetic() -> None:
    """Pairs one ulp inside / outside the range: kept or dropped as potential() would."""
    params = _params(rho=0.05)
    reach = params.neighbour_range
    base = np.array([[3.0, 2.0]])
    offsets = np.nextafter(reach, [0.0, 1.0, 10.0])  # one ulp below, one above
    rng = np.random.default_rng(4)
    pts = [base]
    for r in np.concatenate((offsets, [reach])):
        a = rng.uniform(0, 2 * np.pi, 40)
        pts.append(base + r * np.column_stack((np.cos(a), np.sin(a))))
    pos = np.concatenate(pts)
    _assert_same_pairs(neighbour_pairs(pos, params), _brute_pairs(pos, params))


@given(seed=st.integers(0, 2**32 - 1), n=st.integers(400, 1200),
       scale=st.sampled_from([0.2, 1.0, 5.0, 300.0]))
@settings(derandomize=True, max_examples=25, deadline=None)
def test_search_property(seed: int, n: int, scale: float) -> None:
    rng = np.random.default_rng(seed)
    params = _params(rho=float(rng.choice([0.0, 0.1])), ds=float(rng.uniform(0.3, 2.0)))
    pos = rng.normal(size=(n, 2)) * scale * np.sqrt(n) / 10
    pos[: n // 10] = pos[n // 10 : 2 * (n // 10)]  # coincident robots
    _assert_same_pairs(neighbour_pairs(pos, params), _brute_pairs(pos, params))


def test_grid_and_tree_find_the_same_candidates() -> None:
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(8)
    pos = rng.uniform(-20.0, 20.0, size=(3000, 2))
    x, y = np.ascontiguousarray(pos[:, 0]), np.ascontiguousarray(pos[:, 1])
    assert field_pairs._grid_candidates(x, y, 1.3) is not None  # the grid path, not the fallback
    i, j = field_pairs.candidate_pairs(x, y, 1.3)
    raw = cKDTree(pos).query_pairs(1.3, output_type="ndarray")
    order = np.lexsort((raw[:, 1], raw[:, 0]))
    assert np.array_equal(i, raw[order, 0]) and np.array_equal(j, raw[order, 1])
    assert len(i) > 5000
    sparse = _layout("sparse", 300, rng, 1.0)
    assert field_pairs._grid_candidates(sparse[:, 0].copy(), sparse[:, 1].copy(), 1.0) is None


def test_batch_agrees_with_one_robot_on_a_large_swarm() -> None:
    """The grid path (N well above the KD-tree threshold), checked on a sample of robots."""
    rng = np.random.default_rng(21)
    params = _params(rho=0.05, radius=40.0)
    pos = _layout("uniform", 5000, rng, params.neighbour_range)
    pos[1] = pos[0]  # a coincident pair (collision state)
    phi, grad = potential_batch(pos, HULL, params)
    assert np.all(np.isfinite(phi)) and np.all(np.isfinite(grad))
    for i in np.concatenate(([0, 1], rng.choice(len(pos), 150, replace=False))):
        # neighbours beyond range change nothing (test_field_potential.py): pass a 3 m box only
        box = np.flatnonzero(np.max(np.abs(pos - pos[i]), axis=1) < 3.0)
        p1, g1 = potential(pos[i], pos[box[box != i]], HULL, params)
        assert abs(phi[i] - p1) <= 1e-12 * max(1.0, abs(p1))
        assert np.max(np.abs(grad[i] - g1)) <= 1e-12 * max(1.0, np.max(np.abs(g1)))


# ------------------------------------------------------------------------- BatchField
def _simulate(field: BatchField, pos: np.ndarray, params: FieldParams, steps: int,
              dt: float = 0.05, vmax: float = 1.0) -> int:
    """Run u = -k grad phi (speed-limited) and check every step against potential_batch."""
    for _ in range(steps):
        phi, grad = field(pos)
        ref_phi, ref_grad = potential_batch(pos, HULL, params)
        assert np.array_equal(phi, ref_phi) and np.array_equal(grad, ref_grad)
        v = -params.k * grad
        speed = np.hypot(v[:, 0], v[:, 1])
        v *= np.minimum(1.0, vmax / np.maximum(speed, 1e-300))[:, None]
        pos = pos + dt * v
    return field.builds


@pytest.mark.parametrize("n", [40, 900])
def test_verlet_field_equals_potential_batch_bit_for_bit(n: int) -> None:
    rng = np.random.default_rng(n)
    params = FieldParams(1.0, 0.25, 10.0, 2.0, 2.0, 30.0, robot_radius=0.05)
    pos = _layout("uniform", n, rng, params.neighbour_range)
    field = BatchField(HULL, params, skin_m=0.3)
    builds = _simulate(field, pos, params, steps=40)
    assert field.calls == 40
    assert 1 < builds < 40  # it did reuse the list, and it did rebuild when robots moved


def test_verlet_field_rebuilds_for_a_jump_and_a_new_robot_count() -> None:
    rng = np.random.default_rng(5)
    params = _params(rho=0.1, radius=30.0)
    pos = _layout("uniform", 300, rng, params.neighbour_range)
    field = BatchField(HULL, params, skin_m=0.2)
    field(pos)
    field(pos + 0.099 * np.array([0.6, 0.8]))  # everyone moved skin/2 - 1 mm: list still valid
    assert field.builds == 1
    jumped = pos.copy()
    jumped[7] = pos[8] + [0.01, 0.0]  # one robot lands on another one
    phi, grad = field(jumped)
    assert field.builds == 2
    ref = potential_batch(jumped, HULL, params)
    assert np.array_equal(phi, ref[0]) and np.array_equal(grad, ref[1])
    fewer = jumped[:-3]
    assert np.array_equal(field(fewer)[1], potential_batch(fewer, HULL, params)[1])
    assert field.builds == 3


def test_verlet_field_validates_its_input() -> None:
    params = _params()
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="skin_m"):
            BatchField(HULL, params, skin_m=bad)
    field = BatchField(HULL, params)
    with pytest.raises(ValueError, match="positions"):
        field(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="positions"):
        field([[0.0, np.nan]])
    phi, grad = field(np.zeros((0, 2)))
    assert phi.shape == (0,) and grad.shape == (0, 2)


def test_projection_into_kept_scratch_equals_the_allocating_one() -> None:
    """Hull._project_arrays with reused buffers (BatchField's): same bits, nothing stale leaks
    from a previous, larger or smaller call."""
    rng = np.random.default_rng(12)
    hull = Hull(np.array([[3.0, 0.0], [0.0, 2.0], [-3.0, 0.5], [-1.0, -2.0]]))
    kept: dict[tuple[str, object], np.ndarray] = {}

    def scratch(name: str, dtype: object) -> np.ndarray:
        if (name, dtype) not in kept or len(kept[name, dtype]) < n:
            kept[name, dtype] = np.empty(2 * n, dtype)
        return kept[name, dtype][:n]

    for n in (500, 50, 800, 3):
        pts = rng.uniform(-5.0, 5.0, size=(n, 2))
        pts[: min(n, 4)] = hull.vertices[: min(n, 4)]  # exactly on the outline
        x, y = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
        want = hull._project_arrays(x, y)
        got = hull._project_arrays(x, y, scratch)
        for g, w in zip(got, want, strict=True):
            assert g.dtype == w.dtype and g.tobytes() == w.tobytes()


@pytest.mark.parametrize(("trials", "n"), [(5, 60), (8, 100)])  # KD-tree, grid
def test_verlet_field_with_groups_equals_each_trial_alone(trials: int, n: int) -> None:
    """Independent trials flattened into one array, labels interleaved and not 0..G-1: each
    trial's rows equal potential_batch of that trial alone, bit for bit, step after step (and
    laws.grouped_potential, which composes the same terms, to 1e-12)."""
    from tugswarm.core.laws import grouped_potential

    rng = np.random.default_rng(17)
    params = FieldParams(1.0, 0.25, 10.0, 2.0, 2.0, 8.0, robot_radius=0.05)
    pos = rng.uniform(-4.0, 4.0, size=(trials * n, 2))  # every trial in the same region
    names = np.array([7, 3, 100, 0, 42, 5, 9, 11])[:trials]
    labels = names[rng.permutation(np.repeat(np.arange(trials), n))]
    field = BatchField(HULL, params, skin_m=0.3)
    for _ in range(15):
        phi, grad = field(pos, labels)
        for g in np.unique(labels):
            rows = labels == g
            ref_phi, ref_grad = potential_batch(pos[rows], HULL, params)
            assert phi[rows].tobytes() == ref_phi.tobytes()
            assert grad[rows].tobytes() == ref_grad.tobytes()
        _, dense = np.unique(labels, return_inverse=True)
        other = grouped_potential(pos, HULL, params, dense)
        assert np.allclose(phi, other[0], rtol=1e-12, atol=1e-12)
        assert np.allclose(grad, other[1], rtol=1e-12, atol=1e-12)
        pos = pos - 0.05 * params.k * grad / np.maximum(1.0, np.hypot(*grad.T) * params.k)[:, None]
    assert 1 < field.builds < 15
    builds = field.builds
    field(pos)  # no groups any more: one swarm, so the list is rebuilt
    assert field.builds == builds + 1
    with pytest.raises(ValueError, match="groups"):
        field(pos, labels[:-1])
    with pytest.raises(ValueError, match="groups"):
        field(pos, labels.astype(float))
