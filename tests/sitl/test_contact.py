"""Contact geometry and impulses, checked against the Hull's own queries and conservation laws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.barge import BargeParams, Composite
from sitl.contact import (
    ContactParams, barge_contacts, barge_response, disc_pairs, inverse_effective_mass, pair_response,
)
from sitl.dynamics import TugModelParams, mass_matrices, tug_outline
from tugswarm.core.geometry import Hull

TUG = TugModelParams()
OUTLINE = tug_outline(TUG)
AXES = (TUG.length_m / 2, TUG.beam_m / 2)
HULL = Hull.rectangle(2.0, 0.7)
M_TUG = sum(mass_matrices(TUG))
MINV_TUG = np.linalg.inv(M_TUG)


def test_bow_distance_equals_the_hull_signed_distance_in_any_barge_pose():
    rng = np.random.default_rng(3)
    xy = rng.uniform(-2.0, 2.0, (40, 2))
    yaw = rng.uniform(-math.pi, math.pi, 40)
    barge_xy, barge_yaw = np.array([0.4, -0.3]), 0.7
    c = barge_contacts(xy, yaw, OUTLINE, AXES, HULL, barge_xy, barge_yaw, near_m=10.0)
    bow_world = xy + (TUG.length_m / 2) * np.column_stack((np.cos(yaw), np.sin(yaw)))
    np.testing.assert_allclose(c.bow_point, bow_world, atol=1e-12)
    cb, sb = math.cos(barge_yaw), math.sin(barge_yaw)
    d = bow_world - barge_xy
    in_barge = np.column_stack((cb * d[:, 0] + sb * d[:, 1], -sb * d[:, 0] + cb * d[:, 1]))
    np.testing.assert_allclose(c.bow_distance, HULL.signed_distance(in_barge), atol=1e-12)
    np.testing.assert_allclose(np.hypot(c.normal[:, 0], c.normal[:, 1]), 1.0, atol=1e-12)
    np.testing.assert_allclose(c.bow_normal, HULL.outward_normal(in_barge) @ np.array([[cb, sb], [-sb, cb]]),
                               atol=1e-12)
    # with the exact query limited to the capture range: exact inside it, a lower bound beyond
    lim = barge_contacts(xy, yaw, OUTLINE, AXES, HULL, barge_xy, barge_yaw, near_m=0.01)
    exact = c.bow_distance
    near = exact <= 0.01
    np.testing.assert_allclose(lim.bow_distance[near], exact[near], atol=1e-12)
    assert np.all(lim.bow_distance[~near] <= exact[~near] + 1e-12)
    assert np.all(lim.bow_distance[~near] > 0.01)
    assert near.any() and (~near).any()


def test_outline_penetration_depth_and_normal():
    # bow 3 cm into the port side, tug heading south (-y): pushed out along +y by 3 cm
    xy = np.array([[0.2, 0.35 + TUG.length_m / 2 - 0.03]])
    c = barge_contacts(xy, np.array([-math.pi / 2]), OUTLINE, AXES, HULL, np.zeros(2), 0.0)
    assert c.depth[0] == pytest.approx(0.03)
    np.testing.assert_allclose(c.normal[0], (0.0, 1.0), atol=1e-12)
    assert c.bow_distance[0] == pytest.approx(-0.03)


def test_a_hull_corner_poking_into_the_tug_side_is_found():
    # tug lying broadside just off the corner (1, 0.35): the corner enters its side between outline vertices
    a, b = AXES
    xy = np.array([[1.0 + 0.02, 0.35 + b - 0.01]])  # 1 cm overlap near the corner, tug heading +x
    c = barge_contacts(xy, np.zeros(1), OUTLINE, AXES, HULL, np.zeros(2), 0.0)
    assert c.depth[0] > 0.0
    assert c.normal[0, 1] > 0.5  # pushed up, away from the barge
    no = barge_contacts(xy + [0.0, 0.05], np.zeros(1), OUTLINE, AXES, HULL, np.zeros(2), 0.0)
    assert no.depth[0] < 0.0


def test_disc_pairs_brute_force_and_tree_agree():
    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 12, (150, 2))
    i, j, d = disc_pairs(xy, 0.9)  # kd-tree path (n > 96)
    got = {(a, b): dd for a, b, dd in zip(i.tolist(), j.tolist(), d.tolist())}
    dist = np.hypot(*(xy[None, :, :] - xy[:, None, :]).transpose(2, 0, 1))
    want = {(a, b): float(dist[a, b]) for a, b in zip(*np.nonzero(np.triu(dist < 0.9, 1)))}
    assert got.keys() == want.keys() and len(want) > 20
    for k, dd in want.items():
        assert got[k] == pytest.approx(dd)
    i2, j2, _ = disc_pairs(xy[:60], 0.9)  # brute-force path
    assert set(zip(i2.tolist(), j2.tolist())) == {k for k in want if k[1] < 60}


def test_inverse_effective_mass_of_a_point_mass_and_a_lever():
    m_inv = np.diag([1 / 2.0, 1 / 2.0, 1 / 0.5])
    w, dnu = inverse_effective_mass(m_inv, 0.0, np.zeros((1, 2)), np.array([[1.0, 0.0]]))
    assert w[0] == pytest.approx(0.5) and dnu[0] == pytest.approx((0.5, 0.0, 0.0))
    # push along +y at 1 m ahead: 1/m + r^2/I, and it spins the body counter-clockwise
    w, dnu = inverse_effective_mass(m_inv, 0.0, np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]]))
    assert w[0] == pytest.approx(0.5 + 2.0) and dnu[0, 2] == pytest.approx(2.0)
    # frame invariance: rotate the body and the geometry together
    w2, _ = inverse_effective_mass(m_inv, 1.1, np.array([[math.cos(1.1), math.sin(1.1)]]),
                                   np.array([[-math.sin(1.1), math.cos(1.1)]]))
    assert w2[0] == pytest.approx(w[0])


def test_pair_impulse_conserves_momentum_and_applies_restitution():
    p = ContactParams(restitution=0.5)
    rho = p.tug_collision_radius_m
    xy = np.array([[0.0, 0.0], [2 * rho - 0.01, 0.0]])
    yaw = np.array([0.3, -2.0])
    v = np.array([[0.5, 0.0], [-0.3, 0.0]])  # closing at 0.8 m/s > capture speed: a bounce
    dxy, dnu, dnu_b = pair_response(xy, v, yaw, np.zeros(2, bool), np.array([0]), np.array([1]),
                                    np.array([2 * rho - 0.01]), p, MINV_TUG, np.eye(3), np.zeros(2), 0.0)
    np.testing.assert_allclose(dxy, [[-0.005, 0.0], [0.005, 0.0]])
    assert not dnu_b.any()
    # world momentum change: R(yaw) of (M dnu)[:2] sums to zero (equal and opposite impulses)
    dp = []
    for k in range(2):
        lin = (M_TUG @ dnu[k])[:2]
        c, s = math.cos(yaw[k]), math.sin(yaw[k])
        dp.append((c * lin[0] - s * lin[1], s * lin[0] + c * lin[1]))
    np.testing.assert_allclose(np.sum(dp, axis=0), 0.0, atol=1e-12)
    # normal relative speed after = -e * before
    vw = []
    for k in range(2):
        c, s = math.cos(yaw[k]), math.sin(yaw[k])
        vw.append(v[k] + (c * dnu[k, 0] - s * dnu[k, 1], s * dnu[k, 0] + c * dnu[k, 1]))
    assert (vw[1][0] - vw[0][0]) == pytest.approx(0.5 * 0.8)


def test_an_attached_end_does_not_move_and_passes_its_impulse_to_the_barge():
    p = ContactParams()
    rho = p.tug_collision_radius_m
    comp = Composite(BargeParams(), TUG)
    xy = np.array([[-1.25, 0.0], [-1.25 - 2 * rho + 0.004, 0.0]])
    v = np.array([[0.0, 0.0], [0.05, 0.0]])
    dxy, dnu, dnu_b = pair_response(xy, v, np.zeros(2), np.array([True, False]), np.array([0]), np.array([1]),
                                    np.array([2 * rho - 0.004]), p, MINV_TUG, comp.m_inv, np.zeros(2), 0.0)
    assert not dxy[0].any() and dxy[1, 0] == pytest.approx(-0.004)
    assert dnu[1, 0] < 0.0 and dnu_b[0] > 0.0  # the free tug stops, the barge gets a push along +x
    # momentum: the tug's loss equals the composite's gain (surge, both along the barge x axis)
    assert M_TUG[0, 0] * -dnu[1, 0] == pytest.approx((comp.mass_matrix @ dnu_b)[0])
    # slower than the capture speed: inelastic, both move on together
    assert 0.05 + dnu[1, 0] == pytest.approx(dnu_b[0]) and abs(dnu_b[2]) < 1e-15


def test_barge_response_is_inelastic_below_the_capture_speed():
    p = ContactParams()
    comp = Composite(BargeParams(), TUG)
    xy = np.array([[0.2, 0.35 + TUG.length_m / 2 - 0.002]])  # bow 2 mm into the port side, heading south
    yaw = np.array([-math.pi / 2])
    c = barge_contacts(xy, yaw, OUTLINE, AXES, HULL, np.zeros(2), 0.0)
    v = np.array([[0.0, -0.1]])
    dxy, dnu, dnu_b, approach = barge_response(c, xy, v, yaw, np.zeros(1), p, MINV_TUG, comp.m_inv,
                                               np.zeros(2), np.zeros(2), 0.0, 0.0)
    assert approach[0] == pytest.approx(0.1)
    assert dxy[0] == pytest.approx((0.0, 0.002))
    # after the impulse the bow's normal velocity relative to the (now moving) barge is zero
    cu, su = math.cos(yaw[0]), math.sin(yaw[0])
    vt = v[0] + (cu * dnu[0, 0] - su * dnu[0, 1], su * dnu[0, 0] + cu * dnu[0, 1])
    lever_t, lever_b = c.point[0] - xy[0], c.point[0]
    vt = vt + dnu[0, 2] * np.array([-lever_t[1], lever_t[0]])
    vb = dnu_b[:2] + dnu_b[2] * np.array([-lever_b[1], lever_b[0]])
    assert float((vt - vb) @ c.normal[0]) == pytest.approx(0.0, abs=1e-12)


def test_contact_params_validation_names_the_field():
    with pytest.raises(ValueError, match="capture_speed_mps"):
        ContactParams(capture_speed_mps=-0.1)
    with pytest.raises(ValueError, match="restitution"):
        ContactParams(restitution=1.5)
    with pytest.raises(ValueError, match="workspace_radius_m"):
        ContactParams(workspace_radius_m=0.0)
