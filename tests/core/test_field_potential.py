"""The assembled potential: exact against a transcription of NOTES.md, gradients against finite
differences, one robot == batch, decentralisation, and the states outside the paper's model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tugswarm.field import BETA_COLLISION, FieldParams, Hull, beta, potential, potential_batch

HULLS = [
    Hull.rectangle(2.0, 1.0),
    Hull.from_vertices([(2.0, 0.0), (0.5, 0.75), (-1.5, 0.75), (-1.5, -0.75), (0.5, -0.75)]),
    Hull.regular_polygon(3, 1.2, 0.4),
    Hull.regular_polygon(7, 0.8),
    Hull.from_vertices([(1.4, -0.6), (1.6, 0.4), (0.2, 1.1), (-1.3, 0.5), (-1.0, -0.8)]),
]


def random_params(rng: np.random.Generator, hull: Hull, rho: float | None = None) -> FieldParams:
    ds = rng.uniform(0.4, 2.0)
    rho = rng.choice([0.0, rng.uniform(0.0, 0.3)]) if rho is None else rho
    params = FieldParams(
        ds=ds, dmin=ds * rng.uniform(0.1, 0.9), nu=10 ** rng.uniform(0.0, 3.0),
        kappa=rng.uniform(1.2, 5.0), k=0.1, workspace_radius=1.0, robot_radius=float(rho),
    )
    radius = params.min_workspace_radius(hull) + rng.uniform(0.0, 3.0)
    params = FieldParams(**{**_fields(params), "workspace_radius": radius})
    params.validate_against(hull)
    return params


def _fields(p: FieldParams) -> dict:
    return {n: getattr(p, n) for n in ("ds", "dmin", "nu", "kappa", "k", "workspace_radius",
                                        "robot_radius")}


def random_robot(rng: np.random.Generator, params: FieldParams, m: int) -> tuple:
    """A robot in the workspace and m neighbours around it (some in range, some not)."""
    r = params.workspace_radius * math.sqrt(rng.uniform(0.0, 1.0))
    a = rng.uniform(0.0, 2 * math.pi)
    x = np.array([r * math.cos(a), r * math.sin(a)])
    nbrs = x + rng.uniform(-1.3, 1.3, size=(m, 2)) * params.neighbour_range
    return x, nbrs


# ------------------------------------------------------------------------- exact transcription
def paper_potential(r, nbrs, hull: Hull, ds, dmin, nu, kappa, R):  # noqa: ANN001, ANN201
    """NOTES.md transcribed literally for point robots (no robot_radius anywhere).

    Squares are written as products (``sq``): that is the correctly rounded square, whereas
    Python's ``x ** 2`` goes through libm ``pow`` and may be an ulp off.
    """

    def sq(v: float) -> float:
        return v * v

    def norm(vx: float, vy: float) -> float:
        return math.sqrt(sq(vx) + sq(vy))

    def b_and_db(d: float) -> tuple[float, float]:  # eqs. (2), (3) and d/dd
        if d >= ds:
            return 1.0, 0.0
        b = 1 - ((1 + ds**4) / ds**4) * sq(sq(d) - sq(ds)) / (sq(sq(d) - sq(ds)) + 1)
        db = -((1 + ds**4) / ds**4) * 4 * d * (sq(d) - sq(ds)) / sq(sq(sq(d) - sq(ds)) + 1)
        return b, db

    rx, ry = float(r[0]), float(r[1])
    obstacles = []  # (b, db, grad of d): workspace (j = 0), then every neighbour
    nr = norm(rx, ry)
    obstacles.append((*b_and_db(R - nr), (-rx / nr, -ry / nr)))
    near = []
    for qx, qy in nbrs:
        d = norm(rx - qx, ry - qy)
        if d <= ds:  # N_i
            near.append((d, ((rx - qx) / d, (ry - qy) / d)))
            obstacles.append((*b_and_db(d), near[-1][1]))
    beta_i = 1.0
    for b, _, _ in obstacles:
        beta_i *= b
    gbeta = [0.0, 0.0]
    for j, (_, db, s) in enumerate(obstacles):
        others = 1.0
        for k, (b, _, _) in enumerate(obstacles):
            if k != j:
                others *= b
        gbeta = [gbeta[0] + db * others * s[0], gbeta[1] + db * others * s[1]]
    proj = hull.closest_boundary_point(r)  # rbar (eq. 8); checked against shapely elsewhere
    bx, by = proj.point
    d_o = norm(rx - bx, ry - by)
    gam = sq(d_o)
    ggam = [2 * (rx - bx), 2 * (ry - by)]
    for d, s in near:
        if d <= dmin:
            gam += nu * (dmin - d) ** 3
            ggam = [ggam[0] + -3 * nu * sq(dmin - d) * s[0],
                    ggam[1] + -3 * nu * sq(dmin - d) * s[1]]
    nrb = norm(bx, by)
    gam += sq(hull.r_max - nrb)
    if proj.on_edge:
        tx, ty = proj.tangent
        w = -2 * (hull.r_max - nrb) * (tx * bx + ty * by) / nrb
        ggam = [ggam[0] + w * tx, ggam[1] + w * ty]
    rep = (gam / kappa) * beta_i ** (1 / kappa - 1)
    damp = math.exp(-(beta_i ** (1 / kappa)))
    return gam * damp, [damp * (ggam[0] - rep * gbeta[0]), damp * (ggam[1] - rep * gbeta[1])]


def test_rho_zero_is_the_paper_to_the_last_bit() -> None:
    rng = np.random.default_rng(20080519)
    checked = 0
    for trial in range(1500):
        hull = HULLS[trial % len(HULLS)]
        params = random_params(rng, hull, rho=0.0)
        x, nbrs = random_robot(rng, params, int(rng.integers(0, 10)))
        if hull.contains(x) or beta(x, nbrs, params)[0] < 1e-200:
            continue  # the paper's domain: outside O, no collision
        phi, grad = potential(x, nbrs, hull, params)
        want_phi, want_grad = paper_potential(
            x, nbrs, hull, params.ds, params.dmin, params.nu, params.kappa,
            params.workspace_radius,
        )
        assert phi == want_phi and grad.tolist() == want_grad, (trial, phi, want_phi)
        checked += 1
    assert checked > 1000


# ------------------------------------------------------------------------- finite differences
def _smooth_here(x: np.ndarray, nbrs: np.ndarray, hull: Hull, params: FieldParams) -> bool:
    """Away from every kink of phi by >= 1e-4 (h = 1e-6 stays on one smooth piece)."""
    margin = 1e-4
    if beta(x, nbrs, params)[0] < 1e-3:  # near collision: huge curvature, a different test
        return False
    rho = params.robot_radius
    clearances = [params.workspace_radius - np.linalg.norm(x) - rho]
    clearances += list(np.linalg.norm(nbrs - x, axis=1) - 2 * rho) if len(nbrs) else []
    for d in clearances:  # b is C1 at ds, c is C2 at dmin, both kink at 0
        if min(abs(d - params.ds), abs(d - params.dmin), abs(d)) < margin:
            return False
    here = hull.closest_boundary_point(x)
    ring = x + margin * np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [0.7, 0.7], [-0.7, 0.7]])
    # same boundary feature all around: not at a normal-cone border or on the inner medial axis
    return all(
        (b.on_edge, b.index) == (here.on_edge, here.index)
        for b in map(hull.closest_boundary_point, ring)
    )


def _check_gradient(x: np.ndarray, nbrs: np.ndarray, hull: Hull, params: FieldParams) -> None:
    phi, grad = potential(x, nbrs, hull, params)
    h = 1e-6
    fd = np.array([
        (potential(x + h * e, nbrs, hull, params)[0] - potential(x - h * e, nbrs, hull, params)[0])
        / (2 * h)
        for e in np.eye(2)
    ])
    # Central differences: truncation h^2 |phi'''| / 6 (|phi'''| <~ 1e3 on these configurations,
    # with beta >= 1e-3 and 1e-4 from every kink: ~1e-10) plus rounding ~1e-16 |phi| / h (~1e-10
    # |phi|); 1e-6 relative to the gradient's scale leaves a wide margin and still catches any
    # wrong term (a missing factor is O(1) of the scale).
    scale = 1.0 + np.max(np.abs(grad)) + abs(phi)
    assert np.max(np.abs(fd - grad)) <= 1e-6 * scale, (x, nbrs, grad, fd)


def test_gradient_matches_finite_differences_on_thousands_of_configurations() -> None:
    rng = np.random.default_rng(7)
    checked = 0
    for trial in range(3000):
        hull = HULLS[trial % len(HULLS)]
        params = random_params(rng, hull)
        x, nbrs = random_robot(rng, params, int(rng.integers(0, 9)))
        if trial % 7 == 0:  # some robots inside or on top of the hull, too
            x = rng.uniform(-1.0, 1.0, size=2) * hull.r_max
        if not _smooth_here(x, nbrs, hull, params):
            continue
        _check_gradient(x, nbrs, hull, params)
        checked += 1
    assert checked > 1500


@given(
    hull_index=st.integers(0, len(HULLS) - 1),
    seed=st.integers(0, 2**32 - 1),
    angle=st.floats(0.0, 2 * math.pi),
    gap=st.floats(0.01, 1.5),
)
@settings(derandomize=True, max_examples=300, deadline=None)
def test_gradient_near_the_hull_and_close_neighbours(
    hull_index: int, seed: int, angle: float, gap: float
) -> None:
    """Hypothesis aims at the interesting region: near the outline, neighbours inside dmin."""
    hull = HULLS[hull_index]
    rng = np.random.default_rng(seed)
    params = random_params(rng, hull)
    edge = hull.closest_boundary_point(3 * hull.r_max * np.array([math.cos(angle), math.sin(angle)]))
    x = np.array(edge.point) + (params.robot_radius + gap * params.dmin) * np.array(edge.normal)
    u = rng.normal(size=2)
    nbrs = np.array([x + (2 * params.robot_radius + rng.uniform(0.3, 1.2) * params.dmin)
                     * u / np.linalg.norm(u), x + rng.uniform(-1, 1, size=2) * params.ds])
    if _smooth_here(x, nbrs, hull, params):
        _check_gradient(x, nbrs, hull, params)


# ------------------------------------------------------------------------- one robot == batch
def _swarm(rng: np.random.Generator, hull: Hull, params: FieldParams, n: int) -> np.ndarray:
    r = params.workspace_radius * np.sqrt(rng.uniform(0.0, 1.0, n))
    a = rng.uniform(0.0, 2 * np.pi, n)
    return np.column_stack((r * np.cos(a), r * np.sin(a)))


def _assert_single_equals_batch(pos: np.ndarray, hull: Hull, params: FieldParams) -> None:
    phi, grad = potential_batch(pos, hull, params)
    assert np.all(np.isfinite(phi)) and np.all(np.isfinite(grad))
    for i in range(len(pos)):
        p1, g1 = potential(pos[i], np.delete(pos, i, axis=0), hull, params)
        assert abs(phi[i] - p1) <= 1e-12 * max(1.0, abs(p1))
        assert np.max(np.abs(grad[i] - g1)) <= 1e-12 * max(1.0, np.max(np.abs(g1))), (i, g1)


@given(hull_index=st.integers(0, len(HULLS) - 1), seed=st.integers(0, 2**32 - 1),
       n=st.integers(1, 60))
@settings(derandomize=True, max_examples=120, deadline=None)
def test_batch_agrees_with_one_robot(hull_index: int, seed: int, n: int) -> None:
    hull = HULLS[hull_index]
    rng = np.random.default_rng(seed)
    params = random_params(rng, hull)
    pos = _swarm(rng, hull, params, n)
    if n > 3:  # a tight cluster, a collision and a robot outside the workspace, sometimes
        pos[1] = pos[0] + rng.uniform(-0.5, 0.5, 2) * params.dmin
        pos[2] = pos[0] + [2 * params.robot_radius * rng.uniform(0.5, 1.0), 0.0]
        pos[3] *= rng.choice([1.0, 1.5])
    _assert_single_equals_batch(pos, hull, params)


def test_batch_agrees_with_one_robot_on_a_dense_swarm() -> None:
    rng = np.random.default_rng(3)
    hull = HULLS[0]
    params = FieldParams(1.0, 0.25, 10.0, 2.0, 0.1, 6.0, robot_radius=0.05)
    _assert_single_equals_batch(rng.uniform(-3.0, 3.0, size=(400, 2)), hull, params)


# ------------------------------------------------------------------------- decentralisation
def test_robots_beyond_range_change_nothing_bit_for_bit() -> None:
    rng = np.random.default_rng(11)
    hull = HULLS[1]
    params = FieldParams(1.0, 0.25, 10.0, 2.0, 0.1, 8.0, robot_radius=0.1)
    pos = rng.uniform(-6.0, 6.0, size=(300, 2))
    phi, grad = potential_batch(pos, hull, params)
    for trial in range(30):
        mover = int(rng.integers(len(pos)))
        moved = pos.copy()
        moved[mover] = rng.uniform(-6.0, 6.0, size=2)
        phi2, grad2 = potential_batch(moved, hull, params)
        before = np.linalg.norm(pos - pos[mover], axis=1)
        after = np.linalg.norm(pos - moved[mover], axis=1)
        blind = (before > params.neighbour_range) & (after > params.neighbour_range)
        blind[mover] = False
        assert np.array_equal(phi2[blind], phi[blind]) and np.array_equal(grad2[blind], grad[blind])
    # one robot: neighbours beyond range can be added, removed or moved freely
    x = pos[0]
    nbrs = pos[1:][np.linalg.norm(pos[1:] - x, axis=1) <= params.neighbour_range]
    far = x + (params.neighbour_range + rng.uniform(1e-9, 5.0, size=(20, 1))) * np.column_stack(
        (np.cos(a := rng.uniform(0, 2 * np.pi, 20)), np.sin(a)))
    base = potential(x, nbrs, hull, params)
    for extra in (far, far[:3], far[::-1]):
        mixed = np.concatenate((extra[:5], nbrs, extra[5:]))
        again = potential(x, mixed, hull, params)
        assert again[0] == base[0] and again[1].tolist() == base[1].tolist()


# ------------------------------------------------------------------------- outside the model
@pytest.mark.parametrize("rho", [0.0, 0.2])
def test_robot_inside_the_hull_is_pushed_out_finitely(rho: float) -> None:
    hull = HULLS[1]
    params = FieldParams(1.0, 0.25, 10.0, 2.0, 0.1, 6.0, robot_radius=rho)
    rng = np.random.default_rng(5)
    pts = rng.uniform(-2.0, 2.0, size=(500, 2))
    pts = pts[hull.contains(pts)]
    pts = np.concatenate((pts, hull.vertices, [[0.0, 0.0]]))  # on vertices, at the origin
    none = np.zeros((0, 2))
    results = [potential(p, none, hull, params) for p in pts]  # each robot alone
    phi = np.array([r[0] for r in results])
    grad = np.array([r[1] for r in results])
    assert np.all(np.isfinite(phi)) and np.all(np.isfinite(grad)) and np.all(phi >= 0.0)
    for p, f, g in zip(pts[::25], phi[::25], grad[::25], strict=True):  # batch: the same
        bphi, bgrad = potential_batch(p[None], hull, params)
        assert bphi[0] == pytest.approx(f, rel=1e-12) and np.allclose(bgrad[0], g, rtol=1e-12)
    normal = hull.outward_normal(pts)
    sd = hull.signed_distance(pts)
    # -grad has an outward component (d^2 pulls to contact; g is tangential; beta = 1 here);
    # for rho > 0 the robot is pulled out until its disc only touches (sd = rho)
    deep = sd < -1e-9
    assert np.all(np.sum(-grad[deep] * normal[deep], axis=1) > 0.0)
    on = np.abs(sd) < 1e-12  # on a vertex: contact (rho = 0: zero normal pull) or overlap
    pull = np.sum(-grad[on] * normal[on], axis=1)
    assert np.all(pull > 0.0) if rho else np.all(np.abs(pull) < 1e-12)


@pytest.mark.parametrize("rho", [0.0, 0.2])
def test_robot_outside_the_workspace_escapes_inward(rho: float) -> None:
    hull = HULLS[0]
    params = FieldParams(1.0, 0.25, 10.0, 2.0, 0.1, 6.0, robot_radius=rho)
    for radius in (6.0 - rho, 6.0, 7.0, 1e6):
        for a in np.linspace(0.0, 2 * np.pi, 13):
            x = radius * np.array([math.cos(a), math.sin(a)])
            phi, grad = potential(x, np.zeros((0, 2)), hull, params)
            b, _ = beta(x, np.zeros((0, 2)), params)
            assert b == 0.0 and np.isfinite(phi) and np.all(np.isfinite(grad))
            assert phi == potential_batch(x[None], hull, params)[0][0] > 0.0
            assert np.dot(-grad, x) < 0.0  # -k grad points back inside
            # the escape is at least as strong as the goal term alone
            g0 = np.linalg.norm(grad)
            assert g0 >= phi / params.ds


@pytest.mark.parametrize("rho", [0.0, 0.2])
def test_coincident_and_overlapping_neighbours_stay_finite(rho: float) -> None:
    hull = HULLS[0]
    params = FieldParams(1.0, 0.25, 10.0, 3.0, 0.1, 6.0, robot_radius=rho)
    x = np.array([2.0, 1.5])
    cases = [
        [x],  # exactly coincident: no direction
        [x, x + [0.3, 0.0]],  # coincident + one in range
        [x + [2 * rho, 0.0]],  # discs exactly touching (a point-contact for rho = 0)
        [x + [rho, 0.0]] if rho else [x + [1e-200, 0.0]],  # overlap / 1e-200 m apart
        [x + [1e-9, 0.0]],
    ]
    for nbrs in cases:
        nbrs = np.array(nbrs)
        phi, grad = potential(x, nbrs, hull, params)
        assert np.isfinite(phi) and np.all(np.isfinite(grad)), nbrs
        b, _ = beta(x, nbrs, params)
        assert b < BETA_COLLISION or b > 0.0
        pos = np.concatenate((x[None], nbrs))
        bphi, bgrad = potential_batch(pos, hull, params)
        assert np.all(np.isfinite(bphi)) and np.all(np.isfinite(bgrad))
        assert abs(bphi[0] - phi) <= 1e-12 * phi and np.allclose(bgrad[0], grad, rtol=1e-12)
    # the pair in contact separates: each one's -grad points away from the other
    pair = np.array([x, x + [2 * rho + 1e-12 * (rho == 0), 0.0]])
    _, g = potential_batch(pair, hull, params)
    assert -g[0, 0] < 0.0 < -g[1, 0]
    # coincident only: no escape direction exists, the goal term drives (both robots alike)
    _, g = potential_batch(np.array([x, x]), hull, params)
    np.testing.assert_array_equal(g[0], g[1])


def test_phi_is_gamma_at_contact_and_continuous_into_it() -> None:
    hull = HULLS[0]
    params = FieldParams(1.0, 0.25, 10.0, 2.0, 0.1, 6.0)
    x = np.array([2.0, 1.5])
    at = potential(x, [x + [0.0, 0.0]], hull, params)[0]
    near = potential(x, [x + [1e-9, 0.0]], hull, params)[0]
    assert at == pytest.approx(near, rel=1e-9)


def test_batch_rejects_bad_positions() -> None:
    params = FieldParams(1.0, 0.25, 10.0, 2.0, 0.1, 6.0)
    with pytest.raises(ValueError, match="positions"):
        potential_batch(np.zeros((3, 3)), HULLS[0], params)
    with pytest.raises(ValueError, match="positions"):
        potential_batch([[0.0, math.nan]], HULLS[0], params)
    phi, grad = potential_batch(np.zeros((0, 2)), HULLS[0], params)
    assert phi.shape == (0,) and grad.shape == (0, 2)


def test_one_robot_rejects_non_finite_input() -> None:
    params = FieldParams(1.0, 0.25, 10.0, 2.0, 0.1, 6.0)
    with pytest.raises(ValueError, match="position/neighbours"):
        potential([math.nan, 0.0], np.zeros((0, 2)), HULLS[0], params)
    with pytest.raises(ValueError, match="position/neighbours"):
        potential([2.0, 1.0], [[2.1, math.nan]], HULLS[0], params)
    phi, grad = potential((2.0, 1.0), [(2.1, 1.0)], HULLS[0], params)  # sequences work too
    assert np.isfinite(phi) and grad.shape == (2,)


@pytest.mark.parametrize("rho", [0.05, 0.3])
def test_robot_radius_turns_every_distance_into_a_clearance(rho: float) -> None:
    """Disc tugs of radius rho behave like point robots with distances shortened by the gaps:
    2 rho between robots (b and c_ij), rho to the wall and rho to the barge."""
    hull = HULLS[1]
    disc = FieldParams(1.0, 0.25, 10.0, 2.0, 0.1, 6.0, robot_radius=rho)
    point = FieldParams(1.0, 0.25, 10.0, 2.0, 0.1, 6.0 - rho)  # wall clearance R - |r| - rho
    rng = np.random.default_rng(int(rho * 100))
    for _ in range(200):
        x = rng.uniform(-4.0, 4.0, size=2)
        u = rng.normal(size=(3, 2))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        gaps = rng.uniform(0.01, 1.2, size=3)
        b_disc, g_disc = beta(x, x + (gaps + 2 * rho)[:, None] * u, disc)
        b_point, g_point = beta(x, x + gaps[:, None] * u, point)
        assert b_disc == pytest.approx(b_point, rel=1e-12, abs=1e-300)
        np.testing.assert_allclose(g_disc, g_point, rtol=1e-9, atol=1e-12)
    # the barge: the d^2 term is (sd - rho)^2, zero when the disc touches the top edge y = 0.75
    x = np.array([0.0, 0.75 + rho])
    assert hull.signed_distance(x) == pytest.approx(rho)
    phi, grad = potential(x, np.zeros((0, 2)), hull, disc)
    g = (hull.r_max - 0.75) ** 2  # rbar = (0, 0.75); beta = 1 (wall and robots far)
    assert phi == pytest.approx(g * math.exp(-1.0), rel=1e-12)
    assert abs(grad[1]) < 1e-12  # no normal pull at contact; only g's tangential slide
    inside = potential(x - [0.0, 0.1], np.zeros((0, 2)), hull, disc)[1]
    assert inside[1] < 0.0  # disc overlapping the barge: -grad pushes it out (+y)
