"""The tug core's MAVLink boundary: what the autopilot reports in NED / compass terms arrives in the world frame.

`tugswarm.core.frames` converts positions and headings and is tested on its own (test_frames.py); the
yaw *rate* is negated inline where an ATTITUDE enters the core (MAVLink's yawspeed is clockwise
positive, ENU yaw counter-clockwise), and the NED velocity split is reordered there too. These tests
feed a boat turning clockwise (compass heading increasing) and one moving north-east, and read the
core's own estimate: a wrong sign or a swapped axis shows as an estimate of the wrong sign.
"""

from __future__ import annotations

import math

import pytest

from tugswarm.core import vehicle as vh
from tugswarm.core.frames import enu_to_geodetic, wrap_pi
from tugswarm.core.node import TugCore
from tests.helpers import make_config

CFG = make_config()
DT = 0.1


def _heartbeat(t: float) -> vh.VehicleHeartbeat:
    return vh.VehicleHeartbeat(t=t, sysid=1, vehicle_type=11, autopilot=3, base_mode=1, mode=int(vh.RoverMode.HOLD),
                               mode_name="HOLD", armed=False, system_status=3)


def _gps(t: float, x: float, y: float) -> vh.GpsRaw:
    lat, lon = enu_to_geodetic(x, y, CFG.origin)
    return vh.GpsRaw(t=t, time_s=t, fix_type=3, lat_deg=lat, lon_deg=lon, alt_m=0.0, hdop=0.8, h_acc_m=0.05,
                     vel_acc_mps=0.1, ground_speed_mps=0.0, cog_rad=None, satellites=12)


def _position(t: float, x: float, y: float, ve: float, vn: float, heading_ned: float) -> vh.GlobalPosition:
    lat, lon = enu_to_geodetic(x, y, CFG.origin)
    return vh.GlobalPosition(t=t, time_boot_s=t, lat_deg=lat, lon_deg=lon, alt_m=0.0, relative_alt_m=0.0,
                             vel_north_mps=vn, vel_east_mps=ve, vel_down_mps=0.0, heading_rad=heading_ned)


def _run(core: TugCore, seconds: float, x0: float, y0: float, ve: float, vn: float, heading0_ned: float,
         yawspeed_ned: float) -> float:
    """The autopilot's reports for a boat at (x0, y0) moving (ve, vn) and turning at ``yawspeed_ned``."""
    t = 0.0
    for k in range(round(seconds / DT)):
        t = k * DT
        x, y, heading = x0 + ve * t, y0 + vn * t, wrap_pi(heading0_ned + yawspeed_ned * t)
        events = [_heartbeat(t)] if k % 10 == 0 else []
        events += [_gps(t, x, y), _position(t, x, y, ve, vn, heading),
                   vh.Attitude(t=t, time_boot_s=t, roll_rad=0.0, pitch_rad=0.0, yaw_ned_rad=heading,
                               yaw_rate_radps=yawspeed_ned)]
        for event in events:
            core.handle(event)
    return t


@pytest.mark.parametrize("yawspeed_ned", [0.2, -0.2])
def test_a_clockwise_turn_on_the_compass_is_a_negative_enu_yaw_rate(yawspeed_ned: float) -> None:
    core = TugCore(CFG, "tug1")
    t = _run(core, 3.0, 0.0, 3.0, 0.0, 0.0, heading0_ned=math.pi / 2, yawspeed_ned=yawspeed_ned)
    own = core.own.estimate(t)
    assert own is not None and own.heading_known
    assert own.yaw_rate_radps == pytest.approx(-yawspeed_ned, abs=0.02)
    # compass heading east (pi/2) is ENU yaw 0; turning at yawspeed for t seconds
    assert wrap_pi(own.yaw_rad - (-yawspeed_ned * t)) == pytest.approx(0.0, abs=0.02)


def test_ned_velocity_becomes_east_north_world_velocity() -> None:
    core = TugCore(CFG, "tug1")
    t = _run(core, 3.0, 0.0, 3.0, ve=0.3, vn=-0.1, heading0_ned=math.pi / 2, yawspeed_ned=0.0)
    own = core.own.estimate(t)
    assert own is not None
    assert own.velocity_mps.tolist() == pytest.approx([0.3, -0.1], abs=0.02)
    assert own.position_m.tolist() == pytest.approx([0.3 * t, 3.0 - 0.1 * t], abs=0.05)
