"""The ``capture`` law (tugswarm/core/law_capture.py, docs/capture.md): selectable, decentralised, safe, and it
reaches the hull where the paper's law stalls."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tugswarm.config import parse_config
from tugswarm.core.field_params import FieldParams
from tugswarm.core.geometry import Hull
from tugswarm.core.law_capture import CaptureLaw, safety_filter
from tugswarm.core.law_capture_arcs import arc_coordinates, blocked_half_widths, boundary_at, sees_blockers
from tugswarm.core.laws import LAWS, PaperLaw, make_law
from tugswarm.core.swarm import SwarmParams, random_starts, simulate

PAPER = FieldParams(ds=1.0, dmin=0.25, nu=10.0, kappa=2.0, k=0.1, workspace_radius=6.0)
TUGS = FieldParams(ds=1.5, dmin=0.2, nu=5000.0, kappa=2.0, k=0.15, workspace_radius=8.0, robot_radius=0.25)
RECT = Hull.rectangle(2.0, 1.0)

# A real stall of the paper's law (configs/fig6.toml geometry: 20 robots, 2 x 1 rectangle, ds = 1, dmin = 0.25,
# nu = 10, k = 0.1, kappa = 2, capture 0.02, attached robots hold): the end of a 300 s run from
# random_starts(default_rng(1)) in the annulus 2..3, rounded to 0.1 mm. Six robots are stuck 0.1-0.9 m off the
# hull, four of them inside vertex normal cones (docs/capture.md, "Why the paper's law stalls").
STALL_POSITIONS = [
    [1.126, -0.4613], [0.9488, -0.52], [-1.0198, 0.352], [-1.0416, 0.6546], [1.02, 0.3087], [-1.0348, -0.6277],
    [0.7982, -0.5198], [-1.0198, 0.2], [-0.9606, 0.52], [0.0115, 0.5199], [-1.1398, 0.4889], [1.0199, -0.0578],
    [-0.8572, -0.52], [1.0199, -0.3203], [0.8495, 0.5199], [-0.0489, -0.5199], [1.0599, -0.6379], [-1.02, -0.4642],
    [1.0129, 0.5148], [1.0187, -1.42],
]
STALL_ATTACHED = [0, 1, 1, 0, 1, 0, 1, 1, 1, 1, 0, 1, 1, 1, 1, 1, 0, 1, 1, 0]


def _stall() -> tuple[np.ndarray, np.ndarray]:
    return np.array(STALL_POSITIONS), np.array(STALL_ATTACHED, dtype=bool)


# ------------------------------------------------------------------ selectable by name


def test_registered_and_built_by_name() -> None:
    assert "capture" in LAWS and "paper" in LAWS
    law = make_law("capture")
    assert isinstance(law, CaptureLaw) and law.name == "capture"
    assert make_law("capture", alpha_per_s=2.0).alpha_per_s == 2.0


def test_selectable_in_config() -> None:
    raw = {
        "schema_version": 1,
        "fleet": {"name": "t", "seed": 1},
        "origin": {"lat_deg": 38.9829, "lon_deg": -76.4841, "alt_m": 0.0},
        "barge": {"vertices_m": [[1.0, -0.5], [1.0, 0.5], [-1.0, 0.5], [-1.0, -0.5]]},
        "field": {"ds": 1.0, "dmin": 0.25, "nu": 10.0, "kappa": 2.0, "k": 0.1, "workspace_radius": 6.0},
        "controller": {"law": "capture"},
    }
    assert parse_config(raw).controller.law == "capture"
    with pytest.raises(ValueError, match="controller.law"):
        parse_config({**raw, "controller": {"law": "no-such-law"}})


@pytest.mark.parametrize(("key", "value"), [("alpha_per_s", 0.0), ("lane_factor", 0.9), ("spacing_tolerance_m", -1.0),
                                            ("claim_fraction", 1.0), ("passes", -1)])
def test_bad_options_name_the_option(key: str, value: float) -> None:
    with pytest.raises(ValueError, match=key):
        CaptureLaw(**{key: value})


# ------------------------------------------------------------------ geometry of the landing rule


def test_blocked_arc_is_the_euclidean_disc_on_an_edge_and_across_a_corner() -> None:
    hull = RECT
    # a point 0.6 along the bottom edge (from vertex (-1, -0.5)) and one 0.1 before the corner (1, -0.5)
    pts = np.array([[-0.4, -0.5], [0.9, -0.5]])
    proj = hull.closest_boundary_points(pts)
    s, edge, offset = arc_coordinates(hull, proj.point, proj.on_edge, proj.index)
    ahead, behind = blocked_half_widths(hull, edge, offset, proj.point, 0.25)
    assert ahead[0] == pytest.approx(0.25) and behind[0] == pytest.approx(0.25)
    # across the corner: 0.1 to the vertex, then up the right edge until |(1, y) - (0.9, -0.5)| = 0.25
    assert ahead[1] == pytest.approx(0.1 + math.sqrt(0.25**2 - 0.1**2))
    far, _, _ = boundary_at(hull, s[1:] + ahead[1:])
    assert np.hypot(*(far[0] - pts[1])) == pytest.approx(0.25)


@settings(derandomize=True, max_examples=50, deadline=None)
@given(st.floats(0.0, 6.0))
def test_arc_coordinates_round_trip(s0: float) -> None:
    point, edge, offset = boundary_at(RECT, np.array([s0]))
    proj = RECT.closest_boundary_points(point)
    s, _, _ = arc_coordinates(RECT, proj.point, proj.on_edge, proj.index)
    assert min(abs(s[0] - s0 % RECT.perimeter), RECT.perimeter - abs(s[0] - s0 % RECT.perimeter)) < 1e-9


@settings(derandomize=True, max_examples=60, deadline=None)
@given(st.integers(0, 100_000))
def test_visibility_bound_is_conservative_on_random_convex_hulls(seed: int) -> None:
    """The bounds behind the free-end verification (unrolled offset curve, chord through a vertex) never
    underestimate a distance."""
    rng = np.random.default_rng(seed)
    k = int(rng.integers(3, 9))
    ang = np.sort(rng.uniform(0.0, 2.0 * np.pi, k))
    try:
        hull = Hull.from_vertices(np.column_stack((np.cos(ang), np.sin(ang))) * rng.uniform(0.5, 2.0, (k, 1)))
    except ValueError:
        return
    t = hull.tangents
    if (np.einsum("ij,ij->i", np.roll(t, 1, axis=0), t) < -0.5).any():
        return  # an interior angle below 60 degrees: a disc of radius D may cut the boundary twice (out of scope)
    robots = rng.uniform(-3.0, 3.0, (64, 2))
    proj = hull.closest_boundary_points(robots)
    out = proj.signed_distance > 0.0
    robots, sd, normal = robots[out], proj.signed_distance[out], proj.normal[out]
    s, _, _ = arc_coordinates(hull, proj.point[out], proj.on_edge[out], proj.index[out])
    m = len(robots)
    x = rng.uniform(0.0, 0.4 * hull.perimeter, m)
    radius, rho, height = 0.3, float(rng.uniform(0.0, 0.3)), 0.05
    for direction in (1, -1):
        reach = rng.uniform(0.5, 4.0, m)
        seen = np.array([sees_blockers(hull, normal[i:i + 1], sd[i:i + 1], s[i:i + 1], direction * x[i:i + 1],
                                       direction, radius, rho, height, reach[i])[0] for i in range(m)])
        # every boundary point within `radius` of the target point, lifted rho..rho+height: within reach?
        target, _, _ = boundary_at(hull, s + direction * x)
        grid = np.linspace(0.0, hull.perimeter, 2000, endpoint=False)
        pts, edge, _ = boundary_at(hull, grid)
        # a blocker's centre: on an edge, along its normal; at a vertex, anywhere in the normal cone
        lifts = [hull.normals[edge]]
        nv = hull.normals[(np.arange(k) - 1) % k]
        for w in np.linspace(0.0, 1.0, 9):
            cone = (1 - w) * nv + w * hull.normals
            lifts.append(cone / np.hypot(*cone.T)[:, None])
        for i in np.flatnonzero(seen):
            near = np.hypot(*(pts - target[i]).T) < radius
            centres = [pts[near] + h * lifts[0][near] for h in (rho, rho + height)]
            vert = np.flatnonzero(np.hypot(*(hull.vertices - target[i]).T) < radius)
            centres += [hull.vertices[vert] + h * cone[vert] for cone in lifts[1:] for h in (rho, rho + height)]
            assert np.hypot(*(np.vstack(centres) - robots[i]).T).max() <= reach[i] + 1e-9


def test_a_free_point_round_a_corner_is_verified_through_the_vertex() -> None:
    """In the lane 0.45 from a corner of the 2.1 x 1.05 rectangle, a free point 0.2 round it: its blockers are
    0.90 or less away, within range 1; the unrolled bound (1.39) cannot tell, the chord through the corner can."""
    hull = Hull.rectangle(2.1, 1.05)
    robot = np.array([[0.6, 0.525 + 0.31]])
    proj = hull.closest_boundary_points(robot)
    s, _, _ = arc_coordinates(hull, proj.point, proj.on_edge, proj.index)
    corner_s = hull.edge_lengths[0] + hull.edge_lengths[1]  # the top-right corner (vertex 0 is bottom-left)
    x = np.array([corner_s - 0.195]) - s  # on the right side, 0.195 below the corner (clockwise from the robot)
    args = (hull, proj.normal, proj.signed_distance, s, x, -1, 0.255, 0.0, 0.039)
    assert sees_blockers(*args, 1.0)[0]
    assert not sees_blockers(*args, 0.95)[0]  # not loose either: the chord bound is 0.998
    target, _, _ = boundary_at(hull, s + x)
    lifted = np.array([[1.05 + 0.039, target[0, 1] - 0.255]])  # the farthest possible blocker
    assert np.hypot(*(lifted - robot)[0]) < 1.0


# ------------------------------------------------------------------ decentralised


def _random_swarm(seed: int, n: int, hull: Hull, params: FieldParams) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    p = random_starts(rng, 1, n, hull, params, (0.0, 0.0), (hull.r_max + 0.05, hull.r_max + 1.5))[0]
    # some robots already on the hull, attached
    attached = rng.random(n) < 0.4
    proj = hull.closest_boundary_points(p[attached])
    p[attached] = proj.point + (params.robot_radius + 0.01) * proj.normal
    return p, attached


@settings(derandomize=True, max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([PAPER, TUGS]))
def test_moving_a_robot_beyond_range_changes_nothing(seed: int, params: FieldParams) -> None:
    hull = RECT if params is PAPER else Hull.rectangle(2.2, 0.8)
    p, attached = _random_swarm(seed, 12, hull, params)
    law = CaptureLaw()
    base = law.velocities(p, attached, hull, params)
    rng = np.random.default_rng(seed + 1)
    i = int(rng.integers(len(p)))
    far = np.flatnonzero(np.hypot(*(p - p[i]).T) > params.neighbour_range + 1e-9)
    if not len(far):
        return
    j = int(far[0])
    moved = p.copy()
    for _ in range(100):  # move j somewhere else that is still out of i's range (and clear of the hull)
        cand = rng.uniform(-params.workspace_radius / 2, params.workspace_radius / 2, 2)
        if np.hypot(*(cand - p[i])) > params.neighbour_range + 0.01 and hull.signed_distance(cand) > 0.3:
            moved[j] = cand
            break
    again = law.velocities(moved, attached, hull, params)
    assert np.array_equal(again[i], base[i])


def test_trials_in_one_batch_do_not_see_each_other() -> None:
    p1, a1 = _random_swarm(3, 10, RECT, PAPER)
    p2, a2 = _random_swarm(4, 10, RECT, PAPER)
    law = CaptureLaw()
    both = law.velocities(np.vstack([p1, p2]), np.concatenate([a1, a2]), RECT, PAPER, np.repeat([0, 1], 10))
    assert np.array_equal(both[:10], law.velocities(p1, a1, RECT, PAPER))
    assert np.array_equal(both[10:], law.velocities(p2, a2, RECT, PAPER))


def test_blind_robots_in_the_lane_sweep_by_index_parity() -> None:
    """Two free robots in the lane over a fully attached top edge see no free point they can verify: the even
    robot (within its trial) circulates counter-clockwise, the odd one clockwise, in a batch as alone."""
    law = CaptureLaw()
    lane = law.spacing(PAPER)[2]
    chain = [[x, 0.51] for x in np.arange(-1.0, 1.01, 0.26)]
    p = np.array([[-0.3, 0.5 + lane], [0.3, 0.5 + lane], *chain])
    attached = np.array([False, False] + [True] * len(chain))
    plan = law.plan(p, attached, RECT, PAPER)
    assert not (plan.verified_right[:2] | plan.verified_left[:2]).any()
    assert plan.delta[0] > 1e299 and plan.delta[1] < -1e299
    batch = law.plan(np.vstack([p, p]), np.concatenate([attached, attached]), RECT, PAPER,
                     np.repeat([0, 1], len(p)))
    assert np.array_equal(batch.delta, np.concatenate([plan.delta, plan.delta]))
    one_way = CaptureLaw(sweep_by_parity=False).plan(p, attached, RECT, PAPER)
    assert one_way.delta[0] > 1e299 and one_way.delta[1] > 1e299


def test_attached_robots_hold_and_a_lone_robot_moves_at_the_hull() -> None:
    p, attached = _random_swarm(5, 8, RECT, PAPER)
    u = CaptureLaw().velocities(p, attached, RECT, PAPER)
    assert np.all(u[attached] == 0.0)
    lone = CaptureLaw(speed_limit_mps=0.3).velocities(np.array([[0.2, 2.0]]), np.array([False]), RECT, PAPER)
    assert 0.0 < np.hypot(*lone[0]) <= 0.3 + 1e-12 and lone[0, 1] < 0.0


# ------------------------------------------------------------------ safety


@settings(derandomize=True, max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([PAPER, TUGS]))
def test_filtered_velocity_keeps_every_clearance_through_an_euler_step(seed: int, params: FieldParams) -> None:
    """Prop. 1 of docs/capture.md: with alpha dt <= 1 no pair closes below c_safe, no disc enters the hull."""
    hull = RECT if params is PAPER else Hull.rectangle(2.2, 0.8)
    p, attached = _random_swarm(seed, 14, hull, params)
    law = CaptureLaw()
    c_safe = law.spacing(params)[0]
    rho = params.robot_radius
    dt = 1.0 / law.alpha_per_s
    u = law.velocities(p, attached, hull, params)
    d0 = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1]) + np.eye(len(p)) * 1e9
    for tau in np.linspace(0.0, 1.0, 11):  # within the step, not only at its end
        q = p + tau * dt * u
        d = np.hypot(q[:, None, 0] - q[None, :, 0], q[:, None, 1] - q[None, :, 1]) + np.eye(len(p)) * 1e9
        ok = (d - 2 * rho >= c_safe - 1e-12) | (d >= d0 - 1e-12)  # a pair already closer may only open up
        assert ok.all()
        assert np.all(hull.signed_distance(q) - rho >= -law.dock_speed_mps * dt - 1e-12)


@settings(derandomize=True, max_examples=100, deadline=None)
@given(st.integers(0, 100_000))
def test_safety_filter_is_feasible_and_no_worse_than_slowing_down(seed: int) -> None:
    """Always feasible; never farther from the nominal than merely slowing it down; the nearest feasible
    velocity when one constraint is violated. A robot squeezed between two neighbours (one exactly at
    c_safe, b = 0) slides out instead of stopping (a standoff seen with 50 tugs)."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 7))
    ang = rng.uniform(0.0, 2.0 * np.pi, m)
    a = np.column_stack((np.cos(ang), np.sin(ang)))
    b = -rng.uniform(0.0, 1.0, m) * (rng.random(m) < 0.7)  # many exactly 0
    u0 = rng.uniform(-2.0, 2.0, 2)
    u = safety_filter(u0[None], np.zeros(m, dtype=np.int64), a, b, passes=3)[0]
    assert np.all(a @ u >= b - 1e-9)
    dots = a @ u0
    scale = min([1.0] + [bk / dk for bk, dk in zip(b, dots) if dk < bk])
    assert np.hypot(*(u - u0)) <= np.hypot(*(scale * u0 - u0)) + 1e-9
    violated = dots < b
    if violated.sum() == 1:
        k = int(np.flatnonzero(violated)[0])
        nearest = u0 + (b[k] - dots[k]) * a[k]
        if np.all(a @ nearest >= b - 1e-9):
            assert np.allclose(u, nearest)


def test_squeezed_robot_slides_out() -> None:
    # below: an attached neighbour exactly at c_safe (b = 0); above-left: a free one; nominal: to the left
    a = np.array([[0.181, 0.983], [0.207, -0.978], [0.787, 0.618]])
    a /= np.hypot(*a.T)[:, None]
    b = np.array([0.0, -0.434, -1.96])
    u = safety_filter(np.array([[-2.625, 0.54]]), np.zeros(3, dtype=np.int64), a, b, passes=3)[0]
    assert np.all(a @ u >= b - 1e-12) and u[0] < -1.0


def test_small_random_swarms_never_collide_and_keep_the_spacing() -> None:
    law = CaptureLaw()
    for params, hull, n in ((PAPER, Hull.rectangle(1.2, 0.6), 8), (TUGS, Hull.rectangle(2.2, 0.8), 5)):
        starts = random_starts(np.random.default_rng(7), 3, n, hull, params, (0.0, 0.0), (hull.r_max + 0.3, hull.r_max + 1.2))
        # dt = 0.1 s: alpha dt = 0.5 <= 1, the in-step guarantee holds
        sim = SwarmParams(dt_s=0.1, horizon_s=40.0, capture_tolerance_m=0.02, speed_limit_mps=0.3)
        res = simulate(starts, hull, params, law, sim)
        assert res.collisions.sum() == 0
        assert res.run_min_pair_distance.min() - 2 * params.robot_radius >= law.spacing(params)[0] - 1e-9
        assert res.attached.all()


# ------------------------------------------------------------------ the regression: where the paper's law stalls


def test_paper_law_stall_is_a_true_stall() -> None:
    p, attached = _stall()
    u = PaperLaw().velocities(p, attached, RECT, PAPER)
    assert np.hypot(*u[~attached].T).max() < 1e-3
    res = simulate(p, RECT, PAPER, PaperLaw(), SwarmParams(dt_s=0.05, horizon_s=10.0, capture_tolerance_m=0.02))
    assert res.attached.sum() == attached.sum() == 14


def test_capture_law_attaches_every_robot_from_the_paper_stall() -> None:
    p, attached = _stall()
    sim = SwarmParams(dt_s=0.1, horizon_s=40.0, capture_tolerance_m=0.02, speed_limit_mps=0.3)
    res = simulate(p, RECT, PAPER, CaptureLaw(), sim)
    assert res.attached.all()
    assert res.collisions.sum() == 0
    # the stall's own attached pairs are 0.15 apart (the paper's soft spacing); the law brings none closer
    d = np.hypot(*(res.final_positions[0][:, None] - res.final_positions[0][None]).transpose(2, 0, 1))
    d[np.arange(20), np.arange(20)] = np.inf
    newly = ~attached
    assert d[newly].min() >= CaptureLaw().spacing(PAPER)[0]


def test_a_free_point_past_a_short_edge_is_verified_through_both_its_vertices() -> None:
    """fleet6's barge (2.2 x 0.8), a tug held at the top-left corner, 0.045 clear of it in its normal cone. The
    free point D = 0.704 counter-clockwise lies on the 0.8 m left edge; its blocked arc reaches 0.697 along the
    bottom edge, past the next vertex. Its blockers are at most 1.74 away, within the 2 m range: the chord
    through the bottom-left vertex bounds those beyond it (0.99 + 0.78), the chord through the tug's own vertex
    those on the short edge (0.30 + 0.88). With one vertex only (the tug's own, all the rest ``X + h``) the
    bound was 2.15 and the tug could not announce the point."""
    hull = Hull.rectangle(2.2, 0.8)
    rho, radius, height = 0.25, 0.704, 0.109375
    corner = np.array([-1.1, 0.4])
    normal = np.array([[-0.8386802, 0.5446242]])
    robot = corner + 0.2952212 * normal
    proj = hull.closest_boundary_points(robot)
    s, _, _ = arc_coordinates(hull, proj.point, proj.on_edge, proj.index)
    args = (hull, proj.normal, proj.signed_distance, s, np.array([radius]), +1, radius, rho, height)
    assert sees_blockers(*args, 2.0)[0]
    assert not sees_blockers(*args, 1.7)[0]
    # the farthest possible blocker: on the bottom edge 0.697 past its left vertex, lifted rho + height
    target, _, _ = boundary_at(hull, s + radius)
    x_far = -1.1 + np.sqrt(radius ** 2 - (target[0, 1] + 0.4) ** 2)
    far = np.array([x_far, -0.4 - rho - height])
    assert np.hypot(*(far - robot[0])) < 1.75
