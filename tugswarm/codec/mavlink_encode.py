"""`tugswarm.core.vehicle` commands -> pymavlink messages, one function each (reference §1-2).

Internal module of `tugswarm.codec.mavlink`: the session packs the returned message with its own
sequence number. SI in, MAVLink units out (s -> us, rad wrapped to (-pi, pi]). Pure.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as _ml

from tugswarm.core.vehicle import (
    Arm,
    Heartbeat,
    MavCmd,
    RequestDataStream,
    RequestMessage,
    RequestMessageInterval,
    SetMode,
    VehicleCommand,
    VelocitySetpoint,
)

__all__ = ["MASK_VELOCITY", "MASK_VELOCITY_YAW", "FORCE_ARM", "FORCE_DISARM", "build"]

MASK_VELOCITY_YAW = 2535
"""type_mask: use vx, vy and yaw (as the heading); ignore position, acceleration, yaw rate."""
MASK_VELOCITY = 3559
"""type_mask: use vx, vy only (Rover steers to atan2(vy, vx))."""
FORCE_ARM = 2989
"""COMPONENT_ARM_DISARM param2 that skips the arming checks (GCS.h magic_force_arm_value)."""
FORCE_DISARM = 21196
"""param2 that skips the disarm checks (magic_force_arm_disarm_value)."""


def _wrap_pi(angle: float) -> float:
    wrapped = math.fmod(angle + math.pi, 2.0 * math.pi)
    return (wrapped + 2.0 * math.pi if wrapped < 0 else wrapped) - math.pi


def _command_long(mav: Any, ts: int, tc: int, command: int, *params: float) -> Any:
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    return mav.command_long_encode(ts, tc, command, 0, *p)


def _heartbeat(mav: Any, ts: int, tc: int, t: float, c: Heartbeat) -> Any:
    return mav.heartbeat_encode(_ml.MAV_TYPE_ONBOARD_CONTROLLER, _ml.MAV_AUTOPILOT_INVALID, 0, 0, c.system_status)


def _set_mode(mav: Any, ts: int, tc: int, t: float, c: SetMode) -> Any:
    # param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: the only bit ArduPilot looks at (reference §1.3).
    return _command_long(mav, ts, tc, MavCmd.DO_SET_MODE, _ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, c.mode)


def _arm(mav: Any, ts: int, tc: int, t: float, c: Arm) -> Any:
    magic = (FORCE_ARM if c.arm else FORCE_DISARM) if c.force else 0
    return _command_long(mav, ts, tc, MavCmd.COMPONENT_ARM_DISARM, 1 if c.arm else 0, magic)


def _velocity(mav: Any, ts: int, tc: int, t: float, c: VelocitySetpoint) -> Any:
    mask = MASK_VELOCITY if c.yaw_ned_rad is None else MASK_VELOCITY_YAW
    yaw = 0.0 if c.yaw_ned_rad is None else _wrap_pi(c.yaw_ned_rad)
    return mav.set_position_target_global_int_encode(
        int(t * 1000.0) & 0xFFFFFFFF,  # time_boot_ms: ArduPilot ignores it; our clock, for logs
        ts, tc, _ml.MAV_FRAME_GLOBAL_INT, mask,
        0, 0, 0.0,  # lat, lon, alt: ignored by the mask
        c.vel_north_mps, c.vel_east_mps, 0.0,  # vx north, vy east, vz
        0.0, 0.0, 0.0, yaw, 0.0,  # afx, afy, afz, yaw, yaw_rate
    )


def _interval(mav: Any, ts: int, tc: int, t: float, c: RequestMessageInterval) -> Any:
    if c.interval_s < 0:
        interval_us = -1.0  # stop the stream
    elif c.interval_s == 0:
        interval_us = 0.0  # the autopilot's default rate
    else:
        interval_us = max(1.0, round(c.interval_s * 1e6))
    # param3 must be 0 or ArduPilot answers DENIED (reference §3.2).
    return _command_long(mav, ts, tc, MavCmd.SET_MESSAGE_INTERVAL, c.msg_id, interval_us)


def _request_message(mav: Any, ts: int, tc: int, t: float, c: RequestMessage) -> Any:
    return _command_long(mav, ts, tc, MavCmd.REQUEST_MESSAGE, c.msg_id)


def _data_stream(mav: Any, ts: int, tc: int, t: float, c: RequestDataStream) -> Any:
    return mav.request_data_stream_encode(ts, tc, c.stream_id, c.rate_hz, 1 if c.start else 0)


_BUILDERS: dict[type, Callable[[Any, int, int, float, Any], Any]] = {
    Heartbeat: _heartbeat,
    SetMode: _set_mode,
    Arm: _arm,
    VelocitySetpoint: _velocity,
    RequestMessageInterval: _interval,
    RequestMessage: _request_message,
    RequestDataStream: _data_stream,
}


def build(mav: Any, target_system: int, target_component: int, t: float, command: VehicleCommand) -> Any:
    """The pymavlink message for ``command``, addressed to (target_system, target_component).

    Args:
        mav: the session's pymavlink ``MAVLink`` object (only its ``*_encode`` methods are used).
        t: the session's current time [s] (SET_POSITION_TARGET's time_boot_ms).

    Raises:
        TypeError: ``command`` is not a `tugswarm.core.vehicle` command.
    """
    builder = _BUILDERS.get(type(command))
    if builder is None:
        raise TypeError(f"command: not a vehicle command: {command!r}")
    return builder(mav, target_system, target_component, t, command)
