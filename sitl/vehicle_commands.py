"""COMMAND_LONG / COMMAND_INT as ArduPilot Rover answers them (reference §1.3-1.5, §3.2).

:func:`handle_command` returns the MAV_RESULT; the vehicle sends exactly one COMMAND_ACK with it,
addressed to the requester. Side effects (queued one-shot messages, stream intervals, mode and arming)
go through the :class:`sitl.vehicle.Vehicle` passed in. Unknown commands are UNSUPPORTED.

Pure.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from sitl.autopilot import Mode

if TYPE_CHECKING:
    from sitl.vehicle import Vehicle

__all__ = ["handle_command", "ACCEPTED", "TEMPORARILY_REJECTED", "DENIED", "UNSUPPORTED", "FAILED", "MSG_NAMES"]

ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4

MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_DO_REPOSITION = 192
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_GET_MESSAGE_INTERVAL = 510
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
MAV_CMD_DO_SEND_BANNER = 42428

FORCE_ARM = 2989
FORCE_ARM_DISARM = 21196

MSG_NAMES: dict[int, str] = {
    0: "HEARTBEAT", 1: "SYS_STATUS", 2: "SYSTEM_TIME", 24: "GPS_RAW_INT", 30: "ATTITUDE", 32: "LOCAL_POSITION_NED",
    33: "GLOBAL_POSITION_INT", 36: "SERVO_OUTPUT_RAW", 49: "GPS_GLOBAL_ORIGIN", 62: "NAV_CONTROLLER_OUTPUT",
    74: "VFR_HUD", 87: "POSITION_TARGET_GLOBAL_INT", 148: "AUTOPILOT_VERSION", 193: "EKF_STATUS_REPORT",
    242: "HOME_POSITION", 245: "EXTENDED_SYS_STATE", 252: "NAMED_VALUE_INT",
}
"""Message ids the vehicle can stream or send on request."""
_ACCEPTED_SILENT = frozenset({85})
"""POSITION_TARGET_LOCAL_NED: Rover accepts the interval but never sends it (reference §2.5)."""


def _mode_command(v: Vehicle, base_mode: float, custom_mode: float) -> int:
    # Only bit 1 (CUSTOM_MODE_ENABLED) of param1 matters; MAVSDK's 129 and pymavlink's 1 both pass.
    if not math.isfinite(base_mode) or not (int(base_mode) & 1):
        return DENIED
    if not math.isfinite(custom_mode):
        return FAILED
    return ACCEPTED if v.ap.set_mode(int(custom_mode)) else FAILED


def _arm_disarm(v: Vehicle, p1: float, p2: float) -> int:
    force_arm = p2 in (FORCE_ARM, FORCE_ARM_DISARM)
    if p1 == 1.0:
        return ACCEPTED if v.ap.arm(force=force_arm) else FAILED
    if p1 == 0.0:
        return ACCEPTED if v.ap.disarm(force=p2 == FORCE_ARM_DISARM) else FAILED
    return UNSUPPORTED


def _set_interval(v: Vehicle, msg_id: float, interval_us: float, p3: float) -> int:
    if p3 != 0.0 or not math.isfinite(msg_id) or not math.isfinite(interval_us):
        return DENIED  # "param3 must be 0" (ArduPilot checks it to stay compatible with future use)
    mid = int(msg_id)
    if mid in _ACCEPTED_SILENT:
        return ACCEPTED
    name = MSG_NAMES.get(mid)
    if name is None or not v.streams.knows(name):
        return DENIED
    if interval_us == 0.0:
        v.streams.reset_to_default(name)
    elif interval_us == -1.0:
        v.streams.set_interval(name, None)
    elif interval_us < 0.0 or interval_us > 60e6:
        return DENIED
    else:
        v.streams.set_interval(name, max(interval_us, 1000.0) * 1e-6)
    return ACCEPTED


def _get_interval(v: Vehicle, msg_id: float) -> int:
    mid = int(msg_id) if math.isfinite(msg_id) else -1
    name = MSG_NAMES.get(mid)
    interval = v.streams.interval_us(name) if name is not None and v.streams.knows(name) else 0
    v.send_now("MESSAGE_INTERVAL", v.mav.message_interval_encode(mid, interval))
    return ACCEPTED


def _request_message(v: Vehicle, msg_id: float, p2: float) -> int:
    mid = int(msg_id) if math.isfinite(msg_id) else -1
    if mid == 244:  # MESSAGE_INTERVAL: redirected to GET_MESSAGE_INTERVAL of param2
        return _get_interval(v, p2)
    name = MSG_NAMES.get(mid)
    if name is None or not v.streams.knows(name):
        return FAILED
    if name == "HOME_POSITION" and v.ap.home_ne is None or name == "GPS_GLOBAL_ORIGIN" and v.ap.ekf_origin_ne is None:
        return FAILED
    v.queue_once(name)
    return ACCEPTED


def _reposition(v: Vehicle, params: tuple[float, ...], x: int, y: int, frame: int | None) -> int:
    if frame is None:
        return UNSUPPORTED  # location-carrying command over COMMAND_LONG: no default frame in Rover
    change_modes = int(params[1]) & 1 if math.isfinite(params[1]) else 0
    if not v.ap.in_guided() and not change_modes:
        return DENIED
    if not (abs(x) <= 900_000_000 and abs(y) <= 1_800_000_000) or (x == 0 and y == 0):
        return DENIED
    if not v.ap.in_guided() and not v.ap.set_mode(Mode.GUIDED):
        return FAILED
    north, east = v.geo.to_ne(x * 1e-7, y * 1e-7)
    if not v.ap.guided_location(north, east):
        return FAILED
    if params[0] > 0.0 and not v.ap.set_desired_speed(params[0]):
        return FAILED
    return ACCEPTED


def handle_command(v: Vehicle, command: int, params: tuple[float, ...], x: int = 0, y: int = 0,
                   frame: int | None = None) -> int:
    """Execute one command; ``frame`` is None for COMMAND_LONG (then ``x``/``y`` are unused).

    ``params`` holds the seven float params of COMMAND_LONG, or COMMAND_INT's param1-4 followed by
    ``x``, ``y`` as floats and ``z``.
    """
    p1, p2, p3 = params[0], params[1], params[2]
    if command == MAV_CMD_DO_SET_MODE:
        return _mode_command(v, p1, p2)
    if command == MAV_CMD_COMPONENT_ARM_DISARM:
        return _arm_disarm(v, p1, p2)
    if command == MAV_CMD_SET_MESSAGE_INTERVAL:
        return _set_interval(v, p1, p2, p3)
    if command == MAV_CMD_GET_MESSAGE_INTERVAL:
        return _get_interval(v, p1)
    if command == MAV_CMD_REQUEST_MESSAGE:
        return _request_message(v, p1, p2)
    if command == MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        if p1 != 1.0:
            return DENIED
        v.queue_once("AUTOPILOT_VERSION")
        return ACCEPTED
    if command == MAV_CMD_GET_HOME_POSITION:
        if v.ap.home_ne is None:
            return FAILED
        v.queue_once("HOME_POSITION")
        v.queue_once("GPS_GLOBAL_ORIGIN")
        return ACCEPTED
    if command == MAV_CMD_DO_SEND_BANNER:
        v.send_banner()
        return ACCEPTED
    if v.tracker:
        return UNSUPPORTED
    if command == MAV_CMD_DO_CHANGE_SPEED:
        if p1 in (2.0, 3.0) or not math.isfinite(p2):  # climb / descent speed
            return DENIED
        return ACCEPTED if v.ap.set_desired_speed(p2) else FAILED
    if command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return ACCEPTED if v.ap.set_mode(Mode.RTL) else FAILED
    if command == MAV_CMD_DO_REPOSITION:
        return _reposition(v, params, x, y, frame)
    return UNSUPPORTED
