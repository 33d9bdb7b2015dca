"""GUIDED inputs decoded the way Rover decodes them (reference §2.1-2.4): masks, frames, timeouts."""

from __future__ import annotations

import math

import pytest

from sitl.autopilot import Autopilot, Mode, NavState
from sitl.autopilot_guided import (
    handle_attitude_target,
    handle_position_target_global_int,
    handle_position_target_local_ned,
)
from sitl.autopilot_nav import TIMEOUT_TEXT
from sitl.params import AutopilotParams, ParamTable

HEADING_EAST = math.pi / 2  # NED yaw


def _guided(fix: bool = True, yaw: float = HEADING_EAST, at=(10.0, 20.0)) -> Autopilot:
    ap = Autopilot(ParamTable(AutopilotParams(sysid=1)))
    ap.update_nav(NavState(north_m=at[0], east_m=at[1], yaw_rad=yaw, fix=fix))
    for k in range(60):
        ap.step(k * 0.02, 0.02)
    assert ap.set_mode(Mode.GUIDED)
    return ap


def _local(ap: Autopilot, mask: int, frame: int = 1, x=0.0, y=0.0, vx=0.0, vy=0.0, yaw=0.0, yaw_rate=0.0) -> bool:
    return handle_position_target_local_ned(ap, frame, mask, x, y, vx, vy, yaw, yaw_rate)


def _target(ap: Autopilot) -> tuple[str, float, float, float]:
    g = ap.guided
    return g.submode, g.desired_yaw_rad, g.desired_yaw_rate_rad_s, g.desired_speed_mps


def test_entering_guided_on_a_boat_starts_in_loiter() -> None:
    ap = _guided()
    assert ap.guided.submode == "loiter"
    assert ap.desired_location() == pytest.approx((10.0, 20.0))


def test_ignored_outside_guided_and_local_ned_ignored_before_the_ekf_origin() -> None:
    ap = _guided(fix=False)  # no fix: no EKF origin yet
    assert ap.ekf_origin_ne is None
    assert not _local(ap, 3559, vx=0.2)
    to_ne = lambda lat, lon: (lat, lon)  # noqa: E731 - a stand-in projection
    assert handle_position_target_global_int(ap, 5, 3559, 0, 0, 0.2, 0.0, 0.0, 0.0, to_ne)  # no origin check
    assert ap.guided.submode == "heading_speed"
    ap.set_mode(Mode.HOLD)
    assert not _local(ap, 3559, vx=0.2) and not handle_position_target_global_int(ap, 5, 3559, 0, 0, 0.2, 0, 0, 0, to_ne)
    assert not _local(_guided(), 3559, frame=12, vx=0.2)  # unsupported frame


def test_velocity_only_becomes_heading_and_forward_speed_clipped_to_wp_speed() -> None:
    ap = _guided()
    assert _local(ap, 3559, vx=1.0, vy=1.0)  # NE at 1.41 m/s
    assert _target(ap) == pytest.approx(("heading_speed", math.pi / 4, 0.0, ap.p.wp_speed_mps))
    _local(ap, 3559, vx=-0.2, vy=0.0)  # south: always forward, never astern
    assert _target(ap)[1] == pytest.approx(math.pi) and _target(ap)[3] == pytest.approx(0.2)


def test_zero_velocity_steers_north_at_zero_speed() -> None:
    # Inferred from Rover's code by the reference (not observed): atan2(0, 0) = 0 -> heading north.
    ap = _guided()
    _local(ap, 3559)
    assert _target(ap) == ("heading_speed", 0.0, 0.0, 0.0)


def test_negative_body_vx_turns_the_boat_around() -> None:
    # Inferred from code: BODY_NED velocity only -> heading = atan2(vy, vx) + yaw, speed +|v|.
    ap = _guided(yaw=HEADING_EAST)
    _local(ap, 3559, frame=8, vx=-0.3)
    assert _target(ap)[1] == pytest.approx(-math.pi / 2) and _target(ap)[3] == pytest.approx(0.3)


def test_velocity_with_yaw_reverses_when_vx_is_negative() -> None:
    ap = _guided()
    _local(ap, 2535, vx=0.3, vy=0.0, yaw=0.5)
    assert _target(ap) == pytest.approx(("heading_speed", 0.5, 0.0, 0.3))
    _local(ap, 2535, vx=-0.3, vy=0.0, yaw=0.5)
    assert _target(ap) == pytest.approx(("heading_speed", 0.5, 0.0, -0.3))


@pytest.mark.parametrize(("mask", "frame", "expected"), [
    (2503, 1, ("heading_speed", 0.7, 0.0, 0.4)),  # MAVSDK set_velocity_ned: VZ not ignored
    (1511, 1, ("turn_rate_speed", None, 0.2, 0.4)),  # velocity + yaw rate
    (1479, 8, ("turn_rate_speed", None, 0.2, 0.4)),  # MAVSDK set_velocity_body
    (2559, 1, ("heading_speed", 0.7, 0.0, 0.0)),  # yaw only
    (1535, 1, ("turn_rate_speed", None, 0.2, 0.0)),  # yaw rate only
    (4039, 8, ("heading_speed", HEADING_EAST, 0.0, 0.4)),  # MAVProxy "velocity 0.4 0 0": FORCE bit set
])
def test_masks_are_read_in_pairs_ignoring_z_and_force(mask, frame, expected) -> None:
    ap = _guided()
    assert _local(ap, mask, frame=frame, vx=0.4, vy=0.0, yaw=0.7, yaw_rate=0.2)
    submode, heading, rate, speed = _target(ap)
    assert submode == expected[0] and speed == pytest.approx(expected[3])
    if submode == "heading_speed":
        want = expected[1] + (HEADING_EAST if frame == 8 and mask != 4039 else 0.0)
        assert heading == pytest.approx(want)
    else:
        assert rate == pytest.approx(expected[2])


def test_acceleration_not_ignored_is_rejected_with_rovers_text() -> None:
    ap = _guided()
    before = _target(ap)
    assert _local(ap, 3559 & ~(64 | 128), vx=0.3)
    assert _target(ap) == before
    # Rover's text, cut to the 50 characters one STATUSTEXT carries
    assert ap.statustexts[-1][1] == "Ignoring SET_POSITION_TARGET_LOCAL_NED; set ACC_IGNORE in mask"[:50]
    _local(ap, 3559 & ~64, vx=0.3)  # one of the pair is enough
    assert ap.guided.submode == "heading_speed"


@pytest.mark.parametrize(("frame", "expected"), [
    (1, (1.0, 2.0)),  # LOCAL_NED: from the EKF origin (the first fix, here (10, 20))
    (7, (11.0, 22.0)),  # LOCAL_OFFSET_NED: from the boat
    (8, (8.0, 21.0)),  # BODY_NED: facing east, 1 m ahead = east, 2 m to starboard = south
    (9, (8.0, 21.0)),  # BODY_OFFSET_NED: the code treats it like BODY_NED
])
def test_position_targets_by_frame(frame, expected) -> None:
    ap = _guided()
    ap.update_nav(NavState(north_m=10.0, east_m=20.0, yaw_rad=HEADING_EAST))
    ap.ekf_origin_ne = (0.0, 0.0) if frame == 1 else ap.ekf_origin_ne
    _local(ap, 3580, frame=frame, x=1.0, y=2.0, vx=5.0, yaw=1.0)  # velocity and yaw are ignored
    assert ap.guided.submode == "wp"
    assert ap.wp.destination == pytest.approx(expected)
    assert ap.desired_location() == pytest.approx(expected)


def test_global_int_position_goes_through_the_projection() -> None:
    ap = _guided()
    handle_position_target_global_int(ap, 6, 3580, 389829000, -764841000, 0, 0, 0, 0, lambda lat, lon: (lat, lon))
    assert ap.wp.destination == pytest.approx((38.9829, -76.4841))
    assert not handle_position_target_global_int(ap, 6, 3580, 950000000, 0, 0, 0, 0, 0, lambda a, b: (a, b))


def test_set_attitude_target_thrust_and_heading_or_rate() -> None:
    ap = _guided()
    half = math.sqrt(0.5)
    assert handle_attitude_target(ap, 39, (half, 0.0, 0.0, half), 0.0, 0.5)  # yaw 90 deg
    assert _target(ap) == pytest.approx(("heading_speed", math.pi / 2, 0.0, 0.5 * ap.p.wp_speed_mps))
    assert handle_attitude_target(ap, 163, (1.0, 0.0, 0.0, 0.0), -0.3, -1.0)
    assert _target(ap)[0] == "turn_rate_speed" and _target(ap)[2:] == pytest.approx((-0.3, -ap.p.wp_speed_mps))
    assert not handle_attitude_target(ap, 39 | 64, (1.0, 0.0, 0.0, 0.0), 0.0, 0.5)  # throttle ignored


def test_three_second_timeout_sends_the_text_once_and_loiters() -> None:
    ap = _guided()
    ap.arm()
    t0 = ap.t
    _local(ap, 2535, vx=0.3, yaw=0.0)
    ap.statustexts.clear()
    t = t0
    while t < t0 + 2.99:
        t += 0.02
        ap.step(t, 0.02)
    assert ap.guided.submode == "heading_speed" and not ap.statustexts
    for _ in range(100):
        t += 0.02
        ap.step(t, 0.02)
    assert [text for _, text in ap.statustexts] == [TIMEOUT_TEXT]
    assert TIMEOUT_TEXT == "target not received last 3secs, stopping"
    assert ap.guided.submode == "loiter" and ap.desired_location() is not None
