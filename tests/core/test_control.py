"""Control: the field in the barge frame, back to the world, limited, and mapped onto a Rover boat."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tugswarm.core.control import (ControlParams, body_frame, boat_command, compute, delivered_approach_limit,
                                    delivered_spacing_limit, docking_limit, field_velocity, law_velocity, limit_turn_near_hull)
from tugswarm.core.estimator import BargeEstimate, OwnEstimate
from tugswarm.core.field import potential
from tugswarm.core.geometry import Hull
from tugswarm.core.laws import PaperLaw, make_law
from tests.helpers import make_config

CFG = make_config()
HULL, FIELD = CFG.hull, CFG.field
PARAMS = ControlParams(vmax_mps=0.3, heading_hold_speed_mps=0.03)
LAW = PaperLaw()


def _barge(x: float = 0.0, y: float = 0.0, yaw: float = 0.0, v=(0.0, 0.0), r: float = 0.0) -> BargeEstimate:
    return BargeEstimate(t=0.0, position_m=np.array([x, y]), yaw_rad=yaw, velocity_mps=np.array(v), yaw_rate_radps=r, cov=np.eye(3) * 1e-4)


def _own(x: float, y: float, yaw: float = 0.0) -> OwnEstimate:
    return OwnEstimate(t=0.0, position_m=np.array([x, y]), velocity_mps=np.zeros(2), yaw_rad=yaw, yaw_rate_radps=0.0,
                       position_cov_m2=np.eye(2) * 1e-4, heading_known=True)


def _rot(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def test_body_frame_is_r_of_minus_psi_times_offset() -> None:
    barge = _barge(10.0, 5.0, math.pi / 2)
    np.testing.assert_allclose(body_frame(np.array([10.0, 7.0]), barge), [2.0, 0.0], atol=1e-12)


def test_scalar_paper_law_equals_the_batched_law() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        pts = rng.uniform(-4, 4, size=(6, 2))
        pts = pts[np.abs(HULL.signed_distance(pts)) > 0.3]
        if len(pts) < 2:
            continue
        for limit in (None, 0.3):
            law = PaperLaw(speed_limit_mps=limit)
            u, _ = law_velocity(law, pts[0], pts[1:], HULL, FIELD)
            batch = law.velocities(pts, np.zeros(len(pts), bool), HULL, FIELD)[0]
            np.testing.assert_allclose(u, batch, rtol=1e-9, atol=1e-12)


@settings(derandomize=True, max_examples=40, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-20, 20), st.floats(-20, 20))
def test_field_velocity_rotates_with_the_barge(yaw: float, bx: float, by: float) -> None:
    # The same scene expressed with the barge anywhere, turned anyhow: the world velocity turns with it.
    r_own, r_nb = np.array([0.3, 2.2]), np.array([[1.1, 2.0]])
    ref, _, _ = field_velocity(r_own, r_nb, _barge(), HULL, FIELD, LAW, PARAMS)
    R, b = _rot(yaw), np.array([bx, by])
    moved, _, r_i = field_velocity(R @ r_own + b, (R @ r_nb.T).T + b, _barge(bx, by, yaw), HULL, FIELD, LAW, PARAMS)
    np.testing.assert_allclose(r_i, r_own, atol=1e-9)
    np.testing.assert_allclose(moved, R @ ref, atol=1e-9)


def test_field_velocity_is_minus_k_grad_phi_rotated_back() -> None:
    barge = _barge(1.0, -2.0, 0.7)
    p = np.array([1.0, -2.0]) + _rot(0.7) @ np.array([0.0, 2.5])
    v, phi, _ = field_velocity(p, np.zeros((0, 2)), barge, HULL, FIELD, LAW, ControlParams(vmax_mps=10.0))
    phi_ref, grad = potential(np.array([0.0, 2.5]), np.zeros((0, 2)), HULL, FIELD)
    assert phi == phi_ref
    np.testing.assert_allclose(v, _rot(0.7) @ (-FIELD.k * grad), atol=1e-12)


def test_speed_limit_keeps_direction() -> None:
    p = np.array([0.0, 6.0])
    raw, _, _ = field_velocity(p, np.zeros((0, 2)), _barge(), HULL, FIELD, LAW, ControlParams(vmax_mps=100.0))
    lim, _, _ = field_velocity(p, np.zeros((0, 2)), _barge(), HULL, FIELD, LAW, ControlParams(vmax_mps=0.05))
    assert np.linalg.norm(raw) > 0.05
    assert np.linalg.norm(lim) == pytest.approx(0.05)
    np.testing.assert_allclose(lim / np.linalg.norm(lim), raw / np.linalg.norm(raw), atol=1e-12)


def test_barge_feedforward_adds_the_velocity_of_the_point_under_the_tug() -> None:
    p = np.array([0.0, 3.0])
    still, _, _ = field_velocity(p, np.zeros((0, 2)), _barge(), HULL, FIELD, LAW, ControlParams(vmax_mps=10.0))
    moving, _, _ = field_velocity(p, np.zeros((0, 2)), _barge(v=(0.1, 0.0), r=0.02), HULL, FIELD, LAW, ControlParams(vmax_mps=10.0))
    # v_b + r x d, d = (0, 3): (0.1 - 0.02 * 3, 0)
    np.testing.assert_allclose(moving - still, [0.1 - 0.06, 0.0], atol=1e-12)
    off, _, _ = field_velocity(p, np.zeros((0, 2)), _barge(v=(0.1, 0.0)), HULL, FIELD, LAW,
                               ControlParams(vmax_mps=10.0, barge_feedforward=False))
    np.testing.assert_allclose(off, still, atol=1e-15)


# --- the boat mapping -----------------------------------------------------------------------------


def test_pointing_the_right_way_goes_at_full_field_speed() -> None:
    speed, yaw = boat_command(np.array([0.0, -0.2]), -math.pi / 2, PARAMS)
    assert speed == pytest.approx(0.2) and yaw == pytest.approx(-math.pi / 2)


@pytest.mark.parametrize("error_deg", [0, 30, 60, 89])
def test_forward_speed_falls_with_cos_of_heading_error(error_deg: float) -> None:
    speed, yaw = boat_command(np.array([0.2, 0.0]), math.radians(error_deg), PARAMS)
    assert yaw == pytest.approx(0.0)  # steer to the direction of travel
    assert speed == pytest.approx(0.2 * math.cos(math.radians(error_deg)), abs=1e-12)


@pytest.mark.parametrize("error_deg", [90, 120, 180, -150])
def test_facing_away_turns_in_place(error_deg: float) -> None:
    speed, yaw = boat_command(np.array([0.2, 0.0]), math.radians(error_deg), PARAMS)
    assert speed == 0.0 and yaw == pytest.approx(0.0)


def test_below_the_threshold_the_heading_is_kept_never_north() -> None:
    current = math.radians(-30.0)  # ENU yaw; north would be +90 deg
    for v in (np.zeros(2), np.array([0.01, 0.0]), np.array([0.0, -0.02])):
        _, yaw = boat_command(v, current, PARAMS)
        assert yaw == current


@settings(derandomize=True, max_examples=200, deadline=None)
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-math.pi, math.pi))
def test_boat_never_moves_faster_than_the_field_or_backwards(vx: float, vy: float, current: float) -> None:
    speed, yaw = boat_command(np.array([vx, vy]), current, PARAMS)
    assert 0.0 <= speed <= math.hypot(vx, vy) + 1e-15
    if speed > 0:  # moving: the commanded direction is never more than 90 deg off the field's
        assert math.cos(yaw - math.atan2(vy, vx)) > -1e-12 or math.hypot(vx, vy) < PARAMS.heading_hold_speed_mps


def test_compute_reports_clearance_and_validity() -> None:
    out = compute(_own(0.0, 2.1, yaw=-math.pi / 2), _barge(), np.zeros((0, 2)), HULL, FIELD, LAW, PARAMS)
    assert out.valid
    assert out.clearance_m == pytest.approx(2.1 - 0.35 - 0.25)  # above the long side, minus the disc
    assert out.speed_mps > 0 and out.yaw_rad == pytest.approx(-math.pi / 2, abs=1e-6)
    np.testing.assert_allclose(out.velocity_mps, [0.0, -out.speed_mps], atol=1e-9)


def test_compute_flags_non_finite_input_without_evaluating_the_field() -> None:
    bad = BargeEstimate(t=0.0, position_m=np.array([math.nan, 0.0]), yaw_rad=0.0, velocity_mps=np.zeros(2), yaw_rate_radps=0.0, cov=np.eye(3))
    out = compute(_own(0.0, 3.0), bad, np.zeros((0, 2)), HULL, FIELD, LAW, PARAMS)
    assert not out.valid and out.speed_mps == 0.0
    out = compute(_own(0.0, 3.0), _barge(), np.array([[math.inf, 0.0]]), HULL, FIELD, LAW, PARAMS)
    assert not out.valid


def test_neighbour_changes_the_field_only_within_range() -> None:
    p = np.array([0.0, 3.0])
    alone, _, _ = field_velocity(p, np.zeros((0, 2)), _barge(), HULL, FIELD, LAW, PARAMS)
    far, _, _ = field_velocity(p, np.array([[0.0, 3.0 + FIELD.neighbour_range + 0.01]]), _barge(), HULL, FIELD, LAW, PARAMS)
    near, _, _ = field_velocity(p, np.array([[0.6, 3.0]]), _barge(), HULL, FIELD, LAW, PARAMS)
    np.testing.assert_array_equal(alone, far)
    assert not np.allclose(alone, near)
    assert near[0] < alone[0]  # pushed away from the neighbour on its +x side


def test_hull_type_is_the_config_hull() -> None:
    assert isinstance(HULL, Hull)


class _Recorder:
    """A batched law that records what it was given (the law interface, not a stand-in for a real law)."""

    name = "recorder"

    def __init__(self) -> None:
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []

    def velocities(self, positions, attached, hull, params, groups=None):  # noqa: ANN001, ANN201
        self.calls.append((positions.copy(), attached.copy()))
        return np.tile([0.1, 0.0], (len(positions), 1))


def test_other_laws_get_the_own_tug_first_and_the_neighbours_attached_flags() -> None:
    law = _Recorder()
    barge = _barge(1.0, 0.0, math.pi / 2)
    out = compute(_own(1.0, 3.0), barge, np.array([[2.0, 3.0], [0.0, 3.0]]), HULL, FIELD, law, PARAMS,
                  np.array([True, False]))
    positions, attached = law.calls[-1]
    np.testing.assert_allclose(positions, [[3.0, 0.0], [3.0, -1.0], [3.0, 1.0]], atol=1e-12)  # barge frame
    assert attached.tolist() == [False, True, False]
    np.testing.assert_allclose(out.field_velocity_mps, [0.0, 0.1], atol=1e-12)  # rotated back to the world


def test_docking_limit_caps_only_the_approach_component() -> None:
    params = ControlParams(vmax_mps=1.0, approach_decel_mps2=0.05, dock_speed_mps=0.05)
    r = np.array([0.0, 0.35 + 0.25 + 0.1])  # 0.1 m above the long side (normal +y)
    capped = docking_limit(np.array([0.2, -0.5]), r, HULL, 0.25, params)
    assert capped[1] == pytest.approx(-(math.sqrt(2 * 0.05 * 0.1) + 0.05))
    assert capped[0] == pytest.approx(0.2)  # sliding along the hull untouched
    away = np.array([0.0, 0.5])
    np.testing.assert_array_equal(docking_limit(away, r, HULL, 0.25, params), away)
    slow = np.array([0.0, -0.05])
    np.testing.assert_array_equal(docking_limit(slow, r, HULL, 0.25, params), slow)
    off = ControlParams(vmax_mps=1.0, approach_decel_mps2=None)
    np.testing.assert_array_equal(docking_limit(np.array([0.2, -0.5]), r, HULL, 0.25, off), [0.2, -0.5])


def test_the_paper_law_is_never_capped_by_the_docking_limit() -> None:
    for y in (0.65, 0.8, 1.2, 2.0, 4.0):
        p = np.array([0.3, y])
        a, _, _ = field_velocity(p, np.zeros((0, 2)), _barge(), HULL, FIELD, LAW, PARAMS)
        b, _, _ = field_velocity(p, np.zeros((0, 2)), _barge(), HULL, FIELD, LAW, ControlParams(vmax_mps=0.3, approach_decel_mps2=None))
        np.testing.assert_array_equal(a, b)


def _moving(x: float, y: float, yaw: float, v=(0.0, 0.0), r: float = 0.0) -> OwnEstimate:
    return OwnEstimate(t=0.0, position_m=np.array([x, y]), velocity_mps=np.array(v, dtype=float), yaw_rad=yaw,
                       yaw_rate_radps=r, position_cov_m2=np.eye(2) * 1e-4, heading_known=True)


DOCK = ControlParams(vmax_mps=0.3, approach_decel_mps2=0.025, dock_speed_mps=0.05)
ABOVE_TOP = (0.0, 0.35 + 0.25 + 0.05)  # the tug's disc 5 cm above the long side (outward normal +y)
CAP_AT_5CM = math.sqrt(2 * 0.025 * 0.05) + 0.05


def _limit(own: OwnEstimate, speed: float, barge: BargeEstimate | None = None, params: ControlParams = DOCK) -> float:
    barge = barge or _barge()
    r = body_frame(own.position_m, barge)
    bp = HULL.closest_boundary_point(r)
    return delivered_approach_limit(speed, own, 0.25, bp, bp.signed_distance - 0.25, barge, params)


def test_a_heading_into_the_hull_closes_no_faster_than_the_docking_cap() -> None:
    # Field velocity sliding along the hull, bow 45 deg into it: along the heading the boat would close at s cos 45.
    down45 = -math.pi / 4
    limited = _limit(_moving(*ABOVE_TOP, down45), 0.3)
    assert limited * math.cos(math.pi / 4) == pytest.approx(CAP_AT_5CM)
    assert _limit(_moving(*ABOVE_TOP, math.pi / 4), 0.3) == 0.3  # heading away from the hull: untouched
    assert _limit(_moving(*ABOVE_TOP, 0.0), 0.3) == 0.3  # parallel to the hull
    assert _limit(_moving(*ABOVE_TOP, down45), 0.3, params=ControlParams(vmax_mps=0.3, approach_decel_mps2=None)) == 0.3


def test_the_closing_speed_is_relative_to_the_barge() -> None:
    # The barge moving away from the tug (-y) at 0.04 m/s makes room for 0.04 m/s more closing speed.
    straight_down = -math.pi / 2
    assert _limit(_moving(*ABOVE_TOP, straight_down), 0.3, _barge(v=(0.0, -0.04))) == pytest.approx(CAP_AT_5CM + 0.04)
    assert _limit(_moving(*ABOVE_TOP, straight_down), 0.3, _barge(v=(0.0, 0.04))) == pytest.approx(CAP_AT_5CM - 0.04)


def test_a_lagging_speed_loop_and_a_swinging_bow_take_their_share_of_the_cap() -> None:
    straight_down = -math.pi / 2
    # Already closing at 0.03 m/s over the cap: the command drops by that excess so the autopilot brakes.
    late = _moving(*ABOVE_TOP, straight_down, v=(0.0, -(CAP_AT_5CM + 0.03)))
    assert _limit(late, 0.3) == pytest.approx(CAP_AT_5CM - 0.03)
    # Heading 45 deg into the hull and turning further into it at 0.2 rad/s: the bow (0.25 m ahead) swings
    # towards the hull at 0.2 * 0.25 * cos 45.
    down45 = -math.pi / 4
    swinging = _moving(*ABOVE_TOP, down45, r=-0.2)
    swing = 0.2 * 0.25 * math.cos(math.pi / 4)
    assert _limit(swinging, 0.3) * math.cos(math.pi / 4) == pytest.approx(CAP_AT_5CM - swing)
    assert _limit(_moving(*ABOVE_TOP, down45, r=0.2), 0.3) * math.cos(math.pi / 4) == pytest.approx(CAP_AT_5CM)
    assert _limit(_moving(*ABOVE_TOP, down45, r=-5.0), 0.3) == 0.0  # never negative: the boat does not reverse


def test_near_the_hull_the_commanded_heading_turns_in_small_steps() -> None:
    params = ControlParams(vmax_mps=0.3, hull_heading_step_rad=0.05, hull_turn_clearance_m=0.3)
    assert limit_turn_near_hull(1.0, 0.0, 0.0, params) == pytest.approx(0.05)
    assert limit_turn_near_hull(-1.0, 0.0, 0.0, params) == pytest.approx(-0.05)
    assert limit_turn_near_hull(0.03, 0.0, 0.0, params) == 0.03
    half = 0.05 + (math.pi - 0.05) * 0.5
    assert limit_turn_near_hull(2.5, 0.0, 0.15, params) == pytest.approx(half)
    assert limit_turn_near_hull(2.5, 0.0, 0.3, params) == 2.5  # far enough: any heading
    assert limit_turn_near_hull(-3.0, 3.0, 0.0, params) == pytest.approx(math.remainder(3.05, math.tau))  # across +-pi
    assert limit_turn_near_hull(1.0, 0.0, 0.0, ControlParams(vmax_mps=0.3, hull_heading_step_rad=None)) == 1.0


def test_compute_applies_both_hull_limits() -> None:
    own = _moving(*ABOVE_TOP, -math.pi / 4)
    out = compute(own, _barge(), np.zeros((0, 2)), HULL, FIELD, make_law("capture"), DOCK)
    assert out.valid
    closing = -(out.velocity_mps[1])  # into the hull (-y)
    assert closing <= CAP_AT_5CM + 1e-9
    assert abs(math.remainder(out.yaw_rad - own.yaw_rad, math.tau)) <= DOCK.hull_heading_step_rad + (
        math.pi - DOCK.hull_heading_step_rad) * 0.05 / DOCK.hull_turn_clearance_m + 1e-9


# The contact push (module doc, 7): the disc touches, the capture law has nothing left to do, the magnet is on the bow.
CAPTURE = make_law("capture", corner_steer=False)  # the demo's option for boats
TOP_LEFT = (-1.0, 0.35)
BESIDE_TOP_LEFT = (-0.98, 0.35 + 0.25)  # disc touching the long side 2 cm from the vertex: within the law's landing band
OFF_TOP_LEFT = (-1.0 - 0.25 / math.sqrt(2), 0.35 + 0.25 / math.sqrt(2))  # disc touching the vertex, diagonally


class _Still:
    """A batched law that leaves every robot where it is (the law interface)."""

    name = "still"

    def velocities(self, positions, attached, hull, params, groups=None):  # noqa: ANN001, ANN201
        return np.zeros((len(positions), 2))


def _at_rest_at_the_hull(x: float, y: float, yaw: float, barge: BargeEstimate | None = None):  # noqa: ANN202
    return compute(_moving(x, y, yaw), barge or _barge(), np.zeros((0, 2)), HULL, FIELD, CAPTURE, DOCK)


def test_a_tug_the_law_leaves_at_the_hull_side_on_turns_its_bow_in_before_it_moves() -> None:
    out = _at_rest_at_the_hull(*BESIDE_TOP_LEFT, yaw=0.0)
    assert out.valid
    assert out.speed_mps == 0.0
    assert out.yaw_rad == pytest.approx(-math.pi / 2)  # into the long side (outward normal +y)


def test_with_its_bow_to_the_hull_it_creeps_in_at_dock_speed() -> None:
    out = _at_rest_at_the_hull(*BESIDE_TOP_LEFT, yaw=-math.pi / 2 + 0.05)
    assert out.speed_mps == pytest.approx(DOCK.dock_speed_mps)
    assert out.yaw_rad == pytest.approx(-math.pi / 2)
    assert out.velocity_mps[1] < 0.0 and out.velocity_mps[1] >= -DOCK.dock_speed_mps - 1e-12


def test_at_a_vertex_the_bow_is_turned_to_the_vertex_itself() -> None:
    out = _at_rest_at_the_hull(*OFF_TOP_LEFT, yaw=math.pi / 2)
    assert out.speed_mps == 0.0
    assert out.yaw_rad == pytest.approx(-math.pi / 4)  # from the disc's centre towards (-1, 0.35)


def test_the_push_turns_with_the_barge() -> None:
    yaw_b, b = 0.7, np.array([3.0, -2.0])
    where = _rot(yaw_b) @ np.array(BESIDE_TOP_LEFT) + b
    out = _at_rest_at_the_hull(*where, yaw=0.0, barge=_barge(*b, yaw=yaw_b))
    assert out.speed_mps == 0.0
    assert math.remainder(out.yaw_rad - (yaw_b - math.pi / 2), math.tau) == pytest.approx(0.0, abs=1e-9)


def test_no_push_while_the_law_still_moves_the_tug_or_away_from_the_hull() -> None:
    # Mid-edge the capture law still ascends towards a vertex: the law's heading, along the hull, is kept.
    sliding = _at_rest_at_the_hull(0.3, 0.35 + 0.25, yaw=0.0)
    assert abs(math.remainder(sliding.yaw_rad, math.pi)) < 0.5 and sliding.speed_mps > DOCK.dock_speed_mps
    # A law at rest 5 cm off the hull: beyond the push's 3 cm band the boat stays as it is; within it, it turns in.
    still = _Still()
    for clearance, pushed in ((0.05, False), (0.02, True)):
        out = compute(_moving(-0.98, 0.35 + 0.25 + clearance, 0.0), _barge(), np.zeros((0, 2)), HULL, FIELD, still, DOCK)
        assert out.speed_mps == 0.0
        assert out.yaw_rad == pytest.approx(-math.pi / 2 if pushed else 0.0)
    off = ControlParams(vmax_mps=0.3, approach_decel_mps2=0.025, dock_speed_mps=0.05, contact_push_clearance_m=None)
    side_on = compute(_moving(*BESIDE_TOP_LEFT, 0.0), _barge(), np.zeros((0, 2)), HULL, FIELD, CAPTURE, off)
    assert side_on.yaw_rad == pytest.approx(0.0)  # without the push: the law's near-zero velocity keeps the heading


def test_contact_push_parameters_are_checked() -> None:
    with pytest.raises(ValueError, match="contact_push_clearance_m"):
        ControlParams(vmax_mps=0.3, contact_push_clearance_m=math.nan)
    with pytest.raises(ValueError, match="contact_push_heading_tolerance_rad"):
        ControlParams(vmax_mps=0.3, contact_push_heading_tolerance_rad=0.0)


def test_once_the_disc_overlaps_the_hull_the_laws_backing_out_does_not_stop_the_push() -> None:
    # 2 cm of the disc over the long side: the capture law's nominal is outwards (-e n, 3 gain x 2 cm = 0.06 m/s),
    # a boat obeying it, side-on, backs off and turns round; the push turns the bow in instead.
    inside = _at_rest_at_the_hull(BESIDE_TOP_LEFT[0], BESIDE_TOP_LEFT[1] - 0.02, yaw=0.0)
    assert inside.clearance_m < 0.0
    assert inside.speed_mps == 0.0 and inside.yaw_rad == pytest.approx(-math.pi / 2)
    assert compute(_moving(BESIDE_TOP_LEFT[0], BESIDE_TOP_LEFT[1] - 0.02, 0.0), _barge(), np.zeros((0, 2)), HULL, FIELD,
                   CAPTURE, ControlParams(vmax_mps=0.3, approach_decel_mps2=0.025, dock_speed_mps=0.05,
                                          contact_push_clearance_m=None)).yaw_rad == pytest.approx(math.pi / 2)


class _Away:
    """A batched law that sends every robot straight up (+y, away from the top edge) at a fixed speed."""

    name = "away"

    def __init__(self, speed: float) -> None:
        self.speed = speed

    def velocities(self, positions, attached, hull, params, groups=None):  # noqa: ANN001, ANN201
        return np.tile([0.0, self.speed], (len(positions), 1))


def test_a_law_climbing_away_from_an_overlap_is_obeyed_only_its_overlap_undo_is_ignored() -> None:
    overlap = 0.01  # 1 cm of the disc over the long side, 2 cm from the top-left vertex, side-on
    where = (BESIDE_TOP_LEFT[0], BESIDE_TOP_LEFT[1] - overlap)
    undo = compute(_moving(*where, 0.0), _barge(), np.zeros((0, 2)), HULL, FIELD, _Away(0.05), DOCK)
    climb = compute(_moving(*where, 0.0), _barge(), np.zeros((0, 2)), HULL, FIELD, _Away(0.3), DOCK)
    assert undo.yaw_rad == pytest.approx(-math.pi / 2)  # 0.05 < 0.03 + 5 x 0.01: pushed, bow turned in
    assert climb.yaw_rad == pytest.approx(math.pi / 2)  # a lane climb: the boat turns to follow the law


def test_no_push_beside_a_drifting_barge() -> None:
    # The barge drifting at 0.05 m/s: the pushed command has no feed-forward, so the law's (plus it) is kept.
    drifting = _barge(v=(0.05, 0.0))
    out = compute(_moving(*BESIDE_TOP_LEFT, 0.0), drifting, np.zeros((0, 2)), HULL, FIELD, CAPTURE, DOCK)
    assert out.speed_mps == pytest.approx(0.05, abs=0.02) and abs(out.yaw_rad) < 0.3  # riding along with it


def test_the_push_never_exceeds_vmax() -> None:
    slow = ControlParams(vmax_mps=0.03, approach_decel_mps2=0.025, dock_speed_mps=0.05)
    out = compute(_moving(*BESIDE_TOP_LEFT, -math.pi / 2), _barge(), np.zeros((0, 2)), HULL, FIELD, CAPTURE, slow)
    assert out.valid and out.speed_mps == pytest.approx(0.03)
    with pytest.raises(ValueError, match="contact_push_clearance_m"):
        ControlParams(vmax_mps=0.3, contact_push_clearance_m=-0.01)


def test_a_law_velocity_far_above_vmax_keeps_its_direction_through_the_docking_cap() -> None:
    # the capture law's nominal is its gain x the distance: tens of m/s far off the hull. The docking cap cuts
    # only the normal part, so it is applied after the speed limit; before, it left the part along the hull
    # whole and the tugs of configs/fig8-boats.toml set off nearly sideways (-2.81 rad instead of -1.64)
    law = make_law("capture")
    p = np.array([2.5, 6.0])
    u, _ = law_velocity(law, p, np.zeros((0, 2)), HULL, FIELD)
    assert math.hypot(*u) > 30 * PARAMS.vmax_mps
    cut_first = docking_limit(u, p, HULL, FIELD.robot_radius, PARAMS)
    assert abs(math.atan2(cut_first[1], cut_first[0]) - math.atan2(u[1], u[0])) > 0.3  # what the old order did
    v, _, _ = field_velocity(p, np.zeros((0, 2)), _barge(), HULL, FIELD, law, PARAMS)
    assert math.hypot(*v) == pytest.approx(PARAMS.vmax_mps)
    assert math.atan2(v[1], v[0]) == pytest.approx(math.atan2(u[1], u[0]), abs=1e-9)


SPACING = ControlParams(vmax_mps=0.3, approach_decel_mps2=0.025, spacing_tolerance_m=0.05)
REACH = 2 * FIELD.robot_radius + FIELD.dmin - 0.05 / 2  # the centre distance it aims at: half the tolerance above the floor


HOLDS = np.array([True])


@pytest.mark.parametrize("gap_above_floor", [0.0, 0.01, 0.1, 0.4])
def test_a_tug_heading_for_a_neighbour_can_still_stop_short_of_the_spacing_floor(gap_above_floor: float) -> None:
    ahead = np.array([[REACH + gap_above_floor, 0.0]])
    got = delivered_spacing_limit(0.3, 0.0, _moving(0.0, 0.0, 0.0), ahead, FIELD, SPACING, HOLDS)
    assert got == pytest.approx(min(0.3, math.sqrt(2 * 0.025 * gap_above_floor)), abs=1e-12)
    # a free neighbour may be closing too: each takes half the room
    free = delivered_spacing_limit(0.3, 0.0, _moving(0.0, 0.0, 0.0), ahead, FIELD, SPACING)
    assert free == pytest.approx(min(0.3, math.sqrt(2 * 0.025 * gap_above_floor / 2)), abs=1e-12)


def test_a_tug_too_close_may_dock_along_a_line_that_barely_closes_on_its_neighbour() -> None:
    # 5 mm inside the distance kept beside a neighbour, heading (east) along a line that brings the two 3 mm closer
    # at most (not more than _GRAZE_M, a tug docking beside one): not stopped; a line that closes by 2 cm is
    distance = REACH - 0.005
    own = _moving(0.0, 0.0, 0.0)
    for closer, want in ((0.003, 0.05), (0.02, 0.0)):
        perp = distance - closer
        neighbour = np.array([[math.sqrt(distance**2 - perp**2), perp]])
        assert delivered_spacing_limit(0.05, 0.0, own, neighbour, FIELD, SPACING, HOLDS) == want


def test_a_tug_whose_heading_passes_a_neighbour_with_the_floor_to_spare_keeps_its_speed() -> None:
    own = _moving(0.0, 0.0, 0.0)
    assert delivered_spacing_limit(0.3, 0.0, own, np.array([[0.8, REACH + 0.01]]), FIELD, SPACING, HOLDS) == 0.3
    assert delivered_spacing_limit(0.3, 0.0, own, np.array([[-REACH, 0.0]]), FIELD, SPACING, HOLDS) == 0.3  # behind
    grazing = np.array([[0.8, REACH - 0.01]])
    distance = math.hypot(*grazing[0])
    want = math.sqrt(2 * 0.025 * (distance - REACH)) * distance / 0.8  # its closing speed is the capped one
    assert delivered_spacing_limit(0.3, 0.0, own, grazing, FIELD, SPACING, HOLDS) == pytest.approx(want)


def test_a_turn_that_sweeps_across_a_neighbour_counts_it_head_on() -> None:
    # neither the current heading (east) nor the commanded one (north) passes the neighbour at 45 deg within
    # the floor, but the boat turning between them heads straight at it on the way
    neighbour = np.array([[math.cos(math.pi / 4), math.sin(math.pi / 4)]])
    own = _moving(0.0, 0.0, 0.0)
    assert delivered_spacing_limit(0.3, 0.0, own, neighbour, FIELD, SPACING, HOLDS) == 0.3
    turning = delivered_spacing_limit(0.3, math.pi / 2, own, neighbour, FIELD, SPACING, HOLDS)
    assert turning == pytest.approx(math.sqrt(2 * 0.025 * (1.0 - REACH)))
    assert delivered_spacing_limit(0.3, -math.pi / 2, own, neighbour, FIELD, SPACING, HOLDS) == 0.3  # turning away


def test_a_lagging_speed_loop_takes_its_share_of_the_spacing_cap() -> None:
    ahead = np.array([[REACH + 0.2, 0.0]])
    cap = math.sqrt(2 * 0.025 * 0.2)
    lagging = _moving(0.0, 0.0, 0.0, v=(cap + 0.03, 0.0))
    assert delivered_spacing_limit(0.3, 0.0, lagging, ahead, FIELD, SPACING, HOLDS) == pytest.approx(cap - 0.03)
    assert delivered_spacing_limit(0.3, 0.0, _moving(0.0, 0.0, 0.0, v=(2 * cap, 0.0)), ahead, FIELD, SPACING, HOLDS) == 0.0


def test_the_spacing_limit_can_be_switched_off_and_is_checked() -> None:
    ahead = np.array([[REACH, 0.0]])
    off = ControlParams(vmax_mps=0.3, spacing_tolerance_m=None)
    assert delivered_spacing_limit(0.3, 0.0, _moving(0.0, 0.0, 0.0), ahead, FIELD, off) == 0.3
    for bad in (-0.01, math.nan):
        with pytest.raises(ValueError, match="spacing_tolerance_m"):
            ControlParams(vmax_mps=0.3, spacing_tolerance_m=bad)


class _SteadyLaw:
    """A law that asks for one velocity whatever it sees (so the test is about the boat, not a law)."""

    name = "steady"

    def __init__(self, u: tuple[float, float]) -> None:
        self.u = np.array(u)

    def steer_of_one(self, own, nbrs, attached, hull, params, announcements, kept, t_s):  # noqa: ANN001, ANN201
        return self.u, None


def test_compute_slows_a_tug_whose_heading_closes_on_a_neighbour_the_field_steers_past() -> None:
    # the field points south; the tug still heads 40 deg east of it, where a neighbour lies 0.1 m beyond the
    # floor: the boat mapping alone moves it at 0.3 cos(0.7) along that heading, into the neighbour
    law = _SteadyLaw((0.0, -0.3))
    yaw = -math.pi / 2 + 0.7
    own = _moving(-1.0, 3.0, yaw)
    neighbour = (own.position_m + (REACH + 0.1) * np.array([math.cos(yaw), math.sin(yaw)]))[None, :]
    free = compute(own, _barge(), neighbour, HULL, FIELD, law, ControlParams(vmax_mps=0.3, spacing_tolerance_m=None), HOLDS)
    assert free.speed_mps == pytest.approx(0.3 * math.cos(0.7))
    held = compute(own, _barge(), neighbour, HULL, FIELD, law, SPACING, HOLDS)
    assert held.speed_mps == pytest.approx(math.sqrt(2 * 0.025 * 0.1))
    assert held.yaw_rad == free.yaw_rad == pytest.approx(-math.pi / 2)
