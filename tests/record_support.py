"""Real MAVLink 2 frames for the record tests, encoded by pymavlink itself (not hand-made bytes)."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as ml

__all__ = ["autopilot_frames", "daemon_frames"]


def autopilot_frames(n: int, sysid: int = 7) -> list[bytes]:
    """``n`` frames an ArduPilot Rover autopilot (compid 1) could send, a mix of message types."""
    mav = ml.MAVLink(None, srcSystem=sysid, srcComponent=1)
    out: list[bytes] = []
    for i in range(n):
        kind = i % 4
        if kind == 0:
            msg = mav.heartbeat_encode(ml.MAV_TYPE_SURFACE_BOAT, ml.MAV_AUTOPILOT_ARDUPILOTMEGA, 217, 15, 4)
        elif kind == 1:
            msg = mav.global_position_int_encode(100 * i, 515000000 + i, -1000000 + 2 * i, 1000, 0, 10 * i, -5, 0, 9000)
        elif kind == 2:
            msg = mav.attitude_encode(100 * i, 0.01, -0.02, 1.0 + 0.001 * i, 0.0, 0.0, 0.1)
        else:
            msg = mav.named_value_int_encode(100 * i, b"TS_ATTACH", i % 2)
        out.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return out


def daemon_frames(n: int, sysid: int = 7) -> list[bytes]:
    """``n`` frames a tug daemon (compid 191) sends: heartbeats and velocity setpoints."""
    mav = ml.MAVLink(None, srcSystem=sysid, srcComponent=191)
    out: list[bytes] = []
    for i in range(n):
        if i % 5 == 0:
            msg = mav.heartbeat_encode(ml.MAV_TYPE_ONBOARD_CONTROLLER, ml.MAV_AUTOPILOT_INVALID, 0, 0, 4)
        else:
            msg = mav.set_position_target_global_int_encode(
                100 * i, sysid, 1, ml.MAV_FRAME_GLOBAL_INT, 2535, 0, 0, 0.0, 0.1 * i, -0.05, 0.0, 0, 0, 0, 0.5, 0
            )
        out.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return out
