"""The capture law's one-robot form (law_capture_one.py) equals row 0 of its batch form (law_capture.py).

The daemon evaluates the one-robot form; studies, the lock-step fleet and the other tests evaluate the batch.
The two are separate code, so these tests are what keeps them in step: whoever changes the batch law must
make the same change in ``tugswarm/core/law_capture_one.py``, and a failure here prints the scene and the
first intermediate quantity (of ``CaptureLaw.plan``'s row 0) at which the two forms part.

Scenes: seeded random configurations of several kinds (free roaming, inside the hull, at corners, among
attached robots, blocked on both sides, alone, in the landing band, at the edge of the sensing range, in a
crowd), on several hulls, field parameters and law options. A second test checks that the seeded sweep
really reaches each branch of the law, so the equality cannot pass by only exercising easy cases.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.helpers import make_config
from tugswarm.core.field_params import FieldParams
from tugswarm.core.geometry import Hull
from tugswarm.core.law_capture import CaptureLaw
from tugswarm.core import law_capture_arcs as arcs
from tugswarm.core.law_capture_arcs import arc_coordinates, blocked_half_widths, boundary_at, sees_blockers
from tugswarm.core.law_capture_one import capture_velocity_of_one
from tugswarm.core.laws import OneRobotLaw, make_law, velocity_of_one

TOL = 1e-9
_DEMO = make_config()
HULLS = {
    "demo": _DEMO.hull,
    "rect2x1": Hull.rectangle(2.0, 1.0),
    "hexagon": Hull.regular_polygon(6, 1.5, 0.3),
    "triangle": Hull.regular_polygon(3, 1.2, 0.1),
    "ship": Hull.from_vertices([(2.0, 0.0), (1.2, 0.6), (-1.5, 0.6), (-1.8, 0.0), (-1.5, -0.6), (1.2, -0.6)]),
}
PARAMS = {
    "demo": _DEMO.field,
    "paper": FieldParams(ds=1.0, dmin=0.25, nu=10.0, kappa=2.0, k=0.1, workspace_radius=6.0),
    "tugs": FieldParams(ds=1.5, dmin=0.2, nu=5000.0, kappa=2.0, k=0.15, workspace_radius=8.0, robot_radius=0.25),
}
LAWS = {
    "default": CaptureLaw(),
    "limited": CaptureLaw(speed_limit_mps=0.3),
    "no-parity": CaptureLaw(sweep_by_parity=False),
    "always-circulate": CaptureLaw(approach_height=math.inf),
    "no-yield-no-band": CaptureLaw(yield_margin=0.0, landing_tolerance=0.0),
    "wide-lane": CaptureLaw(lane_factor=1.8, landing_margin=0.1, claim_fraction=0.7, passes=1),
}
KINDS = ("random", "inside", "corner", "attached", "both_sides", "symmetric", "level", "arc_end", "alone", "landing",
         "range_edge", "crowd", "wall")


def _at(hull: Hull, s: float, height: float) -> np.ndarray:
    """The point ``height`` above the boundary at arc coordinate ``s``, along that edge's normal."""
    point, edge, _ = boundary_at(hull, np.array([s]))
    return point[0] + height * hull.normals[edge[0]]


def scene(kind: str, seed: int, hull: Hull, params: FieldParams, law: CaptureLaw
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(own (2,), neighbours (M, 2), attached (M,))`` of one kind, from a seed."""
    rng = np.random.default_rng(seed)
    rho, rng_m, per = params.robot_radius, params.neighbour_range, hull.perimeter
    _, pitch, lane, claim = law.spacing(params)
    s0 = rng.uniform(0.0, per)
    if kind == "random":
        own = rng.uniform(-hull.r_max - 2.0, hull.r_max + 2.0, 2)
        m = int(rng.integers(0, 9))
        nbrs = own + rng.normal(0.0, 0.6 * rng_m, (m, 2))
        return own, nbrs, rng.random(m) < 0.4
    if kind == "inside":
        w = rng.dirichlet(np.ones(len(hull.vertices)))
        own = w @ hull.vertices
        m = int(rng.integers(0, 6))
        nbrs = own + rng.normal(0.0, 0.5 * rng_m, (m, 2))
        return own, nbrs, rng.random(m) < 0.5
    if kind == "corner":
        k = int(rng.integers(len(hull.vertices)))
        v = hull.vertices[k]
        n1, n2 = hull.normals[k - 1], hull.normals[k]
        a1, a2 = math.atan2(n1[1], n1[0]), math.atan2(n2[1], n2[0])
        a = a1 + rng.uniform(-0.3, 1.3) * (((a2 - a1 + math.pi) % (2 * math.pi)) - math.pi)
        own = v + rng.uniform(0.0, 1.6 * lane + rho) * np.array([math.cos(a), math.sin(a)])
        s_v = float(np.concatenate(([0.0], np.cumsum(hull.edge_lengths)[:-1]))[k])
        m = int(rng.integers(0, 5))
        nbrs = np.array([_at(hull, s_v + rng.uniform(-2.0, 2.0) * pitch, rho + rng.uniform(0.0, 0.05))
                         for _ in range(m)]).reshape(-1, 2)
        return own, nbrs, rng.random(m) < 0.7
    if kind == "attached":
        own = _at(hull, s0, rho + rng.uniform(0.0, 2.0) * lane)
        start = s0 + rng.uniform(-2.0, 0.5) * pitch
        m = int(rng.integers(1, 7))
        nbrs = np.array([_at(hull, start + i * pitch * rng.uniform(1.0, 1.15), rho + rng.uniform(0.0, 0.04))
                         for i in range(m)])
        return own, nbrs, rng.random(m) < 0.85
    if kind == "both_sides":
        own = _at(hull, s0, rho + rng.uniform(0.3, 1.3) * lane)
        offsets = [-rng.uniform(0.2, 1.2) * pitch, rng.uniform(0.2, 1.2) * pitch]
        offsets += [o + np.sign(o) * pitch * rng.uniform(0.8, 1.1) for o in offsets if rng.random() < 0.5]
        nbrs = np.array([_at(hull, s0 + o, rho + rng.uniform(0.0, 0.9) * claim) for o in offsets])
        return own, nbrs, rng.random(len(nbrs)) < 0.5
    if kind == "symmetric":  # a blocker right below, mid-edge: both free ends exactly D away (a tie)
        k = int(rng.integers(len(hull.vertices)))
        s_mid = float(np.concatenate(([0.0], np.cumsum(hull.edge_lengths)[:-1]))[k]) + 0.5 * hull.edge_lengths[k]
        own = _at(hull, s_mid, rho + rng.uniform(0.5, 1.2) * lane)
        nbr = _at(hull, s_mid, rho + rng.uniform(0.0, 0.9) * claim)
        return own, nbr.reshape(1, 2), rng.random(1) < 0.5
    if kind == "level":  # neighbours at exactly the own clearance (an axis-aligned edge): ties in the order
        y_top = float(hull.vertices[:, 1].max())
        xs = hull.vertices[hull.vertices[:, 1] == y_top, 0]
        if len(xs) < 2:  # no horizontal top edge: any robots at one height
            xs = np.array([-0.5, 0.5])
        h = rho + rng.uniform(0.0, 1.0) * claim
        m = int(rng.integers(1, 4))
        x = rng.uniform(xs.min(), xs.max(), m + 1)
        return np.array([x[0], y_top + h]), np.column_stack((x[1:], np.full(m, y_top + h))), rng.random(m) < 0.3
    if kind == "arc_end":  # high in the lane just inside one end of an attached robot's blocked arc, where
        # the far end's check passes and the check back from it (sees_blockers' second half) decides
        s_a = s0
        sign = 1.0 if rng.random() < 0.5 else -1.0
        # (the heights at which that happens on these hulls, found by scanning: about 1.2-1.5 lanes, 0.9-1.3
        # with the wide lane; a test below checks that some scenes do depend on the back check)
        height = rng.uniform(1.2, 1.5) if law.lane_factor < 1.5 else rng.uniform(0.9, 1.3)
        own = _at(hull, s_a + sign * pitch * rng.uniform(0.5, 1.0), rho + height * lane)
        nbrs = [_at(hull, s_a, rho + rng.uniform(0.0, 0.03))]
        if rng.random() < 0.5:
            nbrs.append(_at(hull, s_a - sign * pitch * rng.uniform(1.0, 1.1), rho + rng.uniform(0.0, 0.03)))
        return own, np.array(nbrs), np.ones(len(nbrs), dtype=bool)
    if kind == "alone":
        own = _at(hull, s0, rng.uniform(-0.3, 3.0) * lane) if rng.random() < 0.7 else rng.uniform(-5.0, 5.0, 2)
        return own, np.zeros((0, 2)), np.zeros(0, dtype=bool)
    if kind == "landing":  # the own projection within (or just outside) the dead band of a landing point
        band = law.landing_tolerance * params.dmin
        if rng.random() < 0.5:  # next to an attached robot: the landing point is D from it
            nbr = _at(hull, s0, rho + rng.uniform(0.0, 0.03))
            sign = 1.0 if rng.random() < 0.5 else -1.0
            own = _at(hull, s0 + sign * (pitch + rng.uniform(-1.5, 1.5) * max(band, 1e-3)),
                      rho + rng.uniform(0.0, 1.2) * lane)
            return own, nbr.reshape(1, 2), np.array([True])
        k = int(rng.integers(len(hull.vertices)))  # at a vertex
        s_v = float(np.concatenate(([0.0], np.cumsum(hull.edge_lengths)[:-1]))[k])
        own = _at(hull, s_v + rng.uniform(-1.5, 1.5) * max(band, 1e-3), rho + rng.uniform(0.0, 1.2) * lane)
        return own, np.zeros((0, 2)), np.zeros(0, dtype=bool)
    if kind == "range_edge":  # neighbours at the sensing range, exactly or a hair inside or outside
        own = _at(hull, s0, rho + rng.uniform(0.0, 2.0) * lane)
        m = int(rng.integers(1, 6))
        ang = rng.uniform(0.0, 2 * math.pi, m)
        dist = rng_m * (1.0 + rng.choice([-1e-12, 0.0, 1e-12, -1e-3, 1e-3], m))
        nbrs = own + dist[:, None] * np.column_stack((np.cos(ang), np.sin(ang)))
        return own, nbrs, rng.random(m) < 0.5
    if kind == "crowd":  # many neighbours close by: many binding half-planes, some robots squeezed
        own = _at(hull, s0, rho + rng.uniform(0.0, 1.5) * lane)
        m = int(rng.integers(5, 13))
        nbrs = own + rng.normal(0.0, 0.5 * pitch, (m, 2))
        if rng.random() < 0.2:
            nbrs[0] = own  # a neighbour exactly on top of the robot
        return own, nbrs, rng.random(m) < 0.3
    if kind == "wall":  # at the workspace wall, yielding outwards to a free robot just inside it
        c_safe = law.spacing(params)[0]
        a = rng.uniform(0.0, 2 * math.pi)
        rhat = np.array([math.cos(a), math.sin(a)])
        own = rhat * (params.workspace_radius - rho - rng.uniform(-0.05, 0.1))
        nbr = own - (2 * rho + c_safe + rng.uniform(0.0, 0.2) * pitch) * (rhat + rng.normal(0.0, 0.3, 2))
        return own, nbr.reshape(1, 2), np.array([rng.random() < 0.2])
    raise ValueError(f"kind: unknown scene kind {kind!r}")


def _compare(law: CaptureLaw, own: np.ndarray, nbrs: np.ndarray, att: np.ndarray, hull: Hull,
             params: FieldParams, label: str) -> dict:
    """Assert the one-robot form equals the batch's row 0; return the trace. The message names the scene and
    the first of the plan's quantities at which the forms differ."""
    positions = np.vstack([own.reshape(1, 2), nbrs.reshape(-1, 2)])
    attached = np.concatenate([[False], att])
    with np.errstate(divide="ignore"):  # the batch divides by 0 for a neighbour exactly on top (and copes)
        batch = law.velocities(positions, attached, hull, params)[0]
    trace: dict = {}
    one = np.array(capture_velocity_of_one(law, own, nbrs, att, hull, params, trace))
    if np.allclose(one, batch, rtol=0.0, atol=TOL):
        return {**trace, "batch": batch}
    plan = law.plan(positions, attached, hull, params)
    checks = [("s", plan.s[0]), ("clearance", plan.clearance[0]), ("x_right", plan.x_right[0]),
              ("x_left", plan.x_left[0]), ("free_here", plan.free_here[0])]
    if not trace["free_here"]:
        checks += [("verified_right", plan.verified_right[0]), ("verified_left", plan.verified_left[0])]
    checks += [("delta", plan.delta[0]), ("nominal", plan.nominal[0])]
    parted = next((f"{k}: batch {b!r}, one-robot {trace[k]!r}" for k, b in checks
                   if not np.allclose(np.asarray(trace[k], dtype=float), np.asarray(b, dtype=float), rtol=0.0, atol=TOL)),
                  "every plan quantity agrees: the safety filter or the final saturation differ")
    raise AssertionError(
        "the capture law's one-robot form (tugswarm/core/law_capture_one.py) differs from row 0 of its batch "
        "form (CaptureLaw.velocities, law_capture.py): if the batch law changed, make the same change in "
        "law_capture_one.py.\n"
        f"  scene {label}\n  velocity: batch {batch.tolist()}, one-robot {one.tolist()}\n"
        f"  first difference: {parted}\n"
        f"  own = {own.tolist()}\n  neighbours = {nbrs.tolist()}\n  attached = {att.tolist()}\n"
        f"  hull vertices = {hull.vertices.tolist()}\n  params = {params}\n  law = {law}")


@settings(derandomize=True, max_examples=250, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(KINDS), st.sampled_from(sorted(HULLS)),
       st.sampled_from(sorted(PARAMS)), st.sampled_from(sorted(LAWS)))
def test_one_robot_form_equals_row_0_of_the_batch(seed: int, kind: str, hull: str, params: str, law: str) -> None:
    own, nbrs, att = scene(kind, seed, HULLS[hull], PARAMS[params], LAWS[law])
    _compare(LAWS[law], own, nbrs, att, HULLS[hull], PARAMS[params],
             f"kind={kind} seed={seed} hull={hull} params={params} law={law}")


def _back_check_decides(law: CaptureLaw, own: np.ndarray, hull: Hull, params: FieldParams, x: float,
                        direction: int) -> bool:
    """The free point ``x`` passes the far end's bound of ``sees_blockers`` but fails its check back from the
    point (its second half): the rare case that only "arc_end" scenes reach often."""
    proj = hull.closest_boundary_points(own.reshape(1, 2))
    s, _, _ = arc_coordinates(hull, proj.point, proj.on_edge, proj.index)
    _, landing, _, claim = law.spacing(params)
    rho, reach, height = params.robot_radius, params.neighbour_range, law.verify_slack * claim
    sd = proj.signed_distance
    point, edge, offset = boundary_at(hull, s + x)
    ahead, behind = blocked_half_widths(hull, edge, offset, point, landing)
    arc = abs(x) + (ahead if direction > 0 else behind)
    forward = (arcs._within(hull, proj.normal, sd, s, arc, direction, rho, height, reach)  # noqa: SLF001
               | arcs._within_via_vertex(hull, proj.normal, sd, s, arc, direction, rho, height, reach))  # noqa: SLF001
    full = sees_blockers(hull, proj.normal, sd, s, np.array([x]), direction, landing, rho, height, reach)
    return bool(forward[0] and not full[0])


def test_the_seeded_sweep_reaches_every_branch_of_the_law() -> None:
    """A fixed sweep of every kind x hull, checked for equality, counting the branches row 0 took."""
    seen: Counter[str] = Counter()
    law_names = sorted(LAWS)
    for kind in KINDS:
        for h, hull_name in enumerate(sorted(HULLS)):
            for seed in range(20 if kind == "arc_end" else 6):
                law_name = law_names[(seed + h) % len(law_names)]
                law, params = LAWS[law_name], PARAMS[sorted(PARAMS)[seed % len(PARAMS)]]
                hull = HULLS[hull_name]
                own, nbrs, att = scene(kind, 1000 * h + seed, hull, params, law)
                t = _compare(law, own, nbrs, att, hull, params,
                             f"kind={kind} seed={1000 * h + seed} hull={hull_name} law={law_name}")
                band = law.landing_tolerance * params.dmin
                seen["inside the hull"] += t["clearance"] < -params.robot_radius
                seen["free here"] += t["free_here"]
                seen["blocked, verified right"] += not t["free_here"] and t["delta"] == t["x_right"] and t["verified_right"]
                seen["blocked, verified left"] += not t["free_here"] and t["delta"] == t["x_left"] and t["verified_left"]
                seen["own point blocked"] += t["x_right"] > 0.0 and t["x_left"] < 0.0
                seen["blind, aims at the nearer end"] += (not t["free_here"] and not t["verified_right"]
                                                          and not t["verified_left"] and abs(t["delta"]) < 1e299)
                seen["blind, circulates"] += abs(t["delta"]) == 1e300
                seen["in the landing band"] += 0.0 < abs(t["delta"]) <= band
                seen["yields"] += t["yielded"]
                seen["safety filter binds"] += not np.allclose(t["batch"], t["nominal"], rtol=0.0, atol=1e-12)
                seen["attached neighbour"] += bool(att.any())
                seen["alone"] += len(nbrs) == 0
                rn = float(np.hypot(*own))
                wall_b = -law.alpha_per_s * max(params.workspace_radius - rn - params.robot_radius, 0.0)
                seen["the workspace wall binds"] += (not np.allclose(t["batch"], t["nominal"], atol=1e-12)
                                                     and abs(float(-own @ t["batch"]) / rn - wall_b) < 1e-9)
                seen["tie between the free ends"] += not t["free_here"] and t["x_right"] == -t["x_left"]
                if kind == "arc_end" and not t["free_here"]:
                    seen["the check back from the free end decides"] += (
                        _back_check_decides(law, own, hull, params, t["x_right"], +1)
                        or _back_check_decides(law, own, hull, params, t["x_left"], -1))
    assert all(seen[k] >= 3 for k in seen) and len(seen) == 15, f"branches reached: {dict(seen)}"


def test_the_law_offers_the_one_robot_form_and_velocity_of_one_uses_it() -> None:
    law = make_law("capture")
    assert isinstance(law, OneRobotLaw)
    hull, params = HULLS["demo"], PARAMS["demo"]
    own, nbrs, att = scene("attached", 7, hull, params, law)
    u = velocity_of_one(law, own, nbrs, att, hull, params)
    assert u.shape == (2,)
    np.testing.assert_array_equal(u, law.velocity_of_one(own, nbrs, att, hull, params))
    np.testing.assert_allclose(u, law.velocities(np.vstack([own, nbrs]), np.concatenate([[False], att]), hull, params)[0],
                               rtol=0.0, atol=TOL)
    # no flags given: no neighbour attached
    np.testing.assert_array_equal(velocity_of_one(law, own, nbrs, None, hull, params),
                                  law.velocity_of_one(own, nbrs, np.zeros(len(nbrs), dtype=bool), hull, params))


def test_non_finite_positions_and_mismatched_flags_are_rejected_by_name() -> None:
    law, hull, params = LAWS["default"], HULLS["demo"], PARAMS["demo"]
    for own, nbrs in (([math.nan, 1.0], [[0.0, 2.0]]), ([0.0, 2.0], [[math.inf, 2.0]])):
        try:
            capture_velocity_of_one(law, np.array(own), np.array(nbrs), np.array([False]), hull, params)
        except ValueError as exc:
            assert "positions" in str(exc)
        else:
            raise AssertionError("a non-finite position was accepted")
    try:
        capture_velocity_of_one(law, np.array([0.0, 2.0]), np.array([[0.5, 2.0]]), np.array([False, True]), hull, params)
    except ValueError as exc:
        assert "neighbours_attached" in str(exc)
    else:
        raise AssertionError("a flag count that does not match the neighbours was accepted")
