"""GUIDED inputs as Rover decodes them: SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT and SET_ATTITUDE_TARGET.

A transcription of ``Rover/GCS_MAVLink_Rover.cpp`` (``handle_set_position_target_local_ned``,
``handle_set_position_target_global_int``, ``handle_set_attitude_target``), reference §2:

- silently ignored outside GUIDED, for unsupported frames, and (LOCAL_NED only) before the EKF origin;
- type_mask bits are read in pairs: position ignored if X *or* Y is set, velocity if VX or VY,
  acceleration if AX or AY; Z, VZ, AZ and FORCE_SET are never looked at (so MAVSDK's 2503/1479 and
  MAVProxy's 4039 work);
- a mask that does not ignore acceleration is dropped with STATUSTEXT
  "Ignoring SET_POSITION_TARGET_LOCAL_NED; set ACC_IGNORE in mask";
- a position wins over everything else (drive there, then loiter); LOCAL_NED positions are offsets
  from the EKF origin, LOCAL_OFFSET_NED from the boat, BODY_NED and BODY_OFFSET_NED are rotated by the
  current yaw and added to the boat's position (the code treats both alike, the wiki says otherwise);
- a velocity becomes speed ``|v|`` clipped to WP_SPEED and heading ``atan2(vy, vx)`` (body frames add
  the current yaw). Velocity alone drives *forward* at that heading: Rover calls
  ``set_desired_heading_and_speed(heading, +|v|)``, so a negative body vx turns the boat around and
  vx = vy = 0 steers to heading 0 (north) at 0 m/s. This is what the reference infers from the code
  (not observed on a real boat) and it is what we emulate. Velocity with yaw or yaw rate reverses
  (speed negated) when ``vx < 0``, whatever the frame.

Positions are handed to the autopilot in metres (north, east) of the fleet plane. EKF-origin offsets are
added there, a flat-earth step like ArduPilot's own ``Location::offset``.

Pure.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from sitl.autopilot import SEVERITY_INFO, Autopilot
from sitl.rover_control import constrain, wrap_pi

__all__ = [
    "handle_position_target_local_ned",
    "handle_position_target_global_int",
    "handle_attitude_target",
    "LOCAL_FRAMES",
    "GLOBAL_FRAMES",
]

_POS_IGNORE = 0b11  # X | Y
_VEL_IGNORE = 0b11000  # VX | VY
_ACC_IGNORE = 0b11000000  # AX | AY
_YAW_IGNORE = 1024
_YAW_RATE_IGNORE = 2048

MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_OFFSET_NED, MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED = 1, 7, 8, 9
LOCAL_FRAMES = frozenset({MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_OFFSET_NED, MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED})
GLOBAL_FRAMES = frozenset({0, 5, 3, 6, 10, 11})
_BODY_FRAMES = frozenset({MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED})


def _apply(ap: Autopilot, mask: int, msgname: str, target: tuple[float, float] | None, vx: float, vy: float,
           yaw: float, yaw_rate: float, body: bool) -> None:
    """The common tail of both handlers: speed/heading decode, ACC_IGNORE check, sub-mode selection."""
    nav = ap.nav
    assert nav is not None
    pos_ignore = bool(mask & _POS_IGNORE)
    vel_ignore = bool(mask & _VEL_IGNORE)
    acc_ignore = bool(mask & _ACC_IGNORE)
    yaw_ignore = bool(mask & _YAW_IGNORE)
    yaw_rate_ignore = bool(mask & _YAW_RATE_IGNORE)
    speed = 0.0
    heading = 0.0
    if not vel_ignore:
        speed_max = ap.p.wp_speed_mps
        speed = constrain(math.sqrt(vx * vx + vy * vy), -speed_max, speed_max)
        heading = math.atan2(vy, vx)
        if body:
            heading = wrap_pi(heading + nav.yaw_rad)
    if not yaw_ignore:
        heading = wrap_pi(yaw + nav.yaw_rad) if body else yaw
    turn_rate = 0.0 if yaw_rate_ignore else yaw_rate
    direction = 1.0
    if not vel_ignore and (not yaw_ignore or not yaw_rate_ignore) and vx < 0.0:
        direction = -1.0  # Rover uses the x velocity for the direction whatever the frame
    if not acc_ignore:
        ap.text(SEVERITY_INFO, f"Ignoring {msgname}; set ACC_IGNORE in mask")
        return
    if not pos_ignore:
        assert target is not None
        ap.guided_location(*target)
        return
    if not vel_ignore and yaw_ignore and yaw_rate_ignore:
        ap.guided_heading_and_speed(heading, direction * speed)
    elif not vel_ignore and yaw_ignore and not yaw_rate_ignore:
        ap.guided_turn_rate_and_speed(turn_rate, direction * speed)
    elif not vel_ignore and not yaw_ignore and yaw_rate_ignore:
        ap.guided_heading_and_speed(heading, direction * speed)
    elif vel_ignore and not yaw_ignore and yaw_rate_ignore:
        ap.guided_heading_and_speed(heading, 0.0)
    elif vel_ignore and yaw_ignore and not yaw_rate_ignore:
        ap.guided_turn_rate_and_speed(turn_rate, 0.0)


def handle_position_target_local_ned(ap: Autopilot, frame: int, mask: int, x: float, y: float, vx: float,
                                     vy: float, yaw: float, yaw_rate: float) -> bool:
    """SET_POSITION_TARGET_LOCAL_NED; returns False when silently ignored (preconditions of §2.1)."""
    if not ap.in_guided() or ap.ekf_origin_ne is None or ap.nav is None or frame not in LOCAL_FRAMES:
        return False
    nav = ap.nav
    target = None
    if not mask & _POS_IGNORE:
        if frame in _BODY_FRAMES:
            c, s = math.cos(nav.yaw_rad), math.sin(nav.yaw_rad)
            target = (nav.north_m + x * c - y * s, nav.east_m + x * s + y * c)
        elif frame == MAV_FRAME_LOCAL_OFFSET_NED:
            target = (nav.north_m + x, nav.east_m + y)
        else:
            target = (ap.ekf_origin_ne[0] + x, ap.ekf_origin_ne[1] + y)
    _apply(ap, mask, "SET_POSITION_TARGET_LOCAL_NED", target, vx, vy, yaw, yaw_rate, frame in _BODY_FRAMES)
    return True


def handle_position_target_global_int(ap: Autopilot, frame: int, mask: int, lat_int: int, lon_int: int, vx: float,
                                      vy: float, yaw: float, yaw_rate: float,
                                      to_ne: Callable[[float, float], tuple[float, float]]) -> bool:
    """SET_POSITION_TARGET_GLOBAL_INT (no EKF-origin check; altitude ignored).

    Args:
        to_ne: geodetic (lat_deg, lon_deg) to fleet-plane (north_m, east_m).
    """
    if not ap.in_guided() or ap.nav is None or frame not in GLOBAL_FRAMES:
        return False
    target = None
    if not mask & _POS_IGNORE:
        if not (abs(lat_int) <= 900_000_000 and abs(lon_int) <= 1_800_000_000):
            return False  # check_latlng
        target = to_ne(lat_int * 1e-7, lon_int * 1e-7)
    _apply(ap, mask, "SET_POSITION_TARGET_GLOBAL_INT", target, vx, vy, yaw, yaw_rate, False)
    return True


def handle_attitude_target(ap: Autopilot, mask: int, q: Sequence[float], body_yaw_rate: float, thrust: float) -> bool:
    """SET_ATTITUDE_TARGET: thrust in [-1, 1] x WP_SPEED, heading from q or a body yaw rate."""
    if not ap.in_guided() or mask & 64:  # THROTTLE_IGNORE must be clear
        return False
    speed = ap.p.wp_speed_mps * constrain(thrust, -1.0, 1.0)
    if mask & 4:  # YAW_RATE_IGNORE: use the quaternion's yaw
        q0, q1, q2, q3 = q
        heading = math.atan2(2.0 * (q0 * q3 + q1 * q2), 1.0 - 2.0 * (q2 * q2 + q3 * q3))
        ap.guided_heading_and_speed(heading, speed)
    else:
        ap.guided_turn_rate_and_speed(body_yaw_rate, speed)
    return True
