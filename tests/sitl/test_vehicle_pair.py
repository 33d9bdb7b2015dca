"""The in-memory pair test: a scripted pymavlink client against the full SITL (world + Rover), no sockets.

The client plays the tug daemon (sysid = tug's, compid 191): it connects, reads the mode, switches to
GUIDED with DO_SET_MODE, arms, streams velocity setpoints and sees the tug move in the world the way
it asked; then it goes silent and sees Rover's 3 s timeout text and the boat holding station.
Everything runs on sim time, so the test is deterministic and fast.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from sitl.autopilot import Mode  # noqa: E402
from sitl.sim import Sim  # noqa: E402
from tugswarm.config import load_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DAEMON = ("daemon", 1)


class Pair:
    def __init__(self) -> None:
        self.cfg = load_config(ROOT / "configs" / "demo.toml")
        self.sim = Sim.from_config(self.cfg, seed=3)
        self.enc = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
        self.dec = mavlink2.MAVLink(None)
        self.dec.robust_parsing = True
        self.inbox: list[tuple[float, mavlink2.MAVLink_message]] = []

    def send(self, name: str, *args) -> None:
        msg = getattr(self.enc, name + "_encode")(*args)
        self.sim.receive(0, bytes(msg.pack(self.enc)), DAEMON)
        self.enc.seq = (self.enc.seq + 1) % 256

    def run(self, seconds: float, each_s: float = 0.0, action=None) -> None:
        next_action = self.sim.t
        end = self.sim.t + seconds
        while self.sim.t < end - 1e-9:
            if action is not None and self.sim.t >= next_action - 1e-9:
                action()
                next_action += each_s
            poll = self.sim.is_loop_step
            self.sim.step()
            if poll:
                for _key, data in self.sim.poll(0):
                    for msg in self.dec.parse_buffer(data) or []:
                        assert msg.get_type() != "BAD_DATA"
                        self.inbox.append((self.sim.t, msg))

    def last(self, kind: str):
        return next(m for _, m in reversed(self.inbox) if m.get_type() == kind)

    def texts(self) -> list[tuple[float, str]]:
        return [(t, m.text) for t, m in self.inbox if m.get_type() == "STATUSTEXT"]

    @property
    def truth_xy(self) -> np.ndarray:
        return self.sim.world.tug_state().position_m[0]

    def guided_armed(self) -> Pair:
        self.send("heartbeat", 18, 8, 0, 0, 0)
        self.run(2.0)
        hb = self.last("HEARTBEAT")
        assert (hb.type, hb.autopilot, hb.custom_mode, hb.base_mode) == (11, 3, Mode.HOLD, 1)
        self.send("command_long", 1, 1, 176, 0, 1, Mode.GUIDED, 0, 0, 0, 0, 0)
        self.send("command_long", 1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        self.run(1.1)
        acks = [(m.command, m.result, m.target_system, m.target_component) for _, m in self.inbox
                if m.get_type() == "COMMAND_ACK"]
        assert acks == [(176, 0, 1, 191), (400, 0, 1, 191)]
        hb = self.last("HEARTBEAT")
        assert (hb.custom_mode, hb.base_mode) == (Mode.GUIDED, 137)
        return self


def _lat_lon(pair: Pair, x: float, y: float) -> tuple[int, int]:
    from tugswarm.core.frames import enu_to_geodetic
    lat, lon = enu_to_geodetic(x, y, pair.cfg.origin)
    return round(lat * 1e7), round(lon * 1e7)


def test_velocity_setpoints_move_the_tug_then_the_timeout_holds_it() -> None:
    pair = Pair().guided_armed()
    start = pair.truth_xy.copy()  # tug1 starts at (-0.6, 3) facing south
    # the daemon's setpoint: GLOBAL_INT frame, velocity + heading, 0.3 m/s east (vn 0, ve 0.3), 5 Hz
    pair.run(12.0, 0.2, lambda: pair.send("set_position_target_global_int", 0, 1, 1, 5, 2535, 0, 0, 0.0,
                                          0.0, 0.3, 0.0, 0, 0, 0, math.pi / 2, 0.0))
    moved = pair.truth_xy.copy()
    assert moved[0] - start[0] > 2.0 and abs(moved[1] - start[1]) < 0.6
    velocity = pair.sim.world.tug_state().velocity_world_mps[0]
    assert velocity == pytest.approx((0.3, 0.0), abs=0.03)
    gpi = pair.last("GLOBAL_POSITION_INT")  # what the autopilot reports agrees with the truth
    assert abs(gpi.lat - _lat_lon(pair, *moved)[0]) < 2000 and abs(gpi.lon - _lat_lon(pair, *moved)[1]) < 2000
    assert abs(gpi.hdg - 9000) < 300
    last_setpoint = pair.sim.t - 0.2
    pair.run(6.0)
    timeouts = [t for t, text in pair.texts() if text == "target not received last 3secs, stopping"]
    assert len(timeouts) == 1 and 3.0 <= timeouts[0] - last_setpoint <= 3.3
    assert pair.sim.autopilots[0].guided.submode == "loiter"
    pair.run(2.0)
    held = pair.truth_xy.copy()
    pair.run(20.0)
    assert np.linalg.norm(pair.truth_xy - held) < 0.5  # holding station in GUIDED's loiter
    assert pair.last("POSITION_TARGET_GLOBAL_INT").type_mask == 0xFDF8
    assert pair.last("HEARTBEAT").custom_mode == Mode.GUIDED


def test_local_ned_velocity_only_heads_where_the_velocity_points() -> None:
    pair = Pair().guided_armed()
    # north-west at 0.25 m/s: LOCAL_NED, velocity only (mask 3559): vn = +0.177, ve = -0.177
    setpoint = lambda: pair.send("set_position_target_local_ned", 0, 1, 1, 1, 3559, 0, 0, 0,  # noqa: E731
                                 0.177, -0.177, 0, 0, 0, 0, 0, 0)
    pair.run(6.0, 0.25, setpoint)  # turn from south to north-west (135 deg) and speed up
    start = pair.truth_xy.copy()
    pair.run(8.0, 0.25, setpoint)
    delta = pair.truth_xy - start
    assert delta[0] < -1.0 and delta[1] > 1.0
    assert math.degrees(math.atan2(delta[1], delta[0])) == pytest.approx(135.0, abs=10.0)
    assert np.linalg.norm(delta) == pytest.approx(0.25 * 8.0, rel=0.15)
    att = pair.last("ATTITUDE")
    assert math.degrees(att.yaw) == pytest.approx(-45.0, abs=5.0)  # NED yaw of north-west


def test_velocity_with_yaw_and_a_southward_vx_backs_up_as_rover_does() -> None:
    pair = Pair().guided_armed()  # facing south
    start = pair.truth_xy.copy()
    pair.run(8.0, 0.2, lambda: pair.send("set_position_target_global_int", 0, 1, 1, 5, 2535, 0, 0, 0.0,
                                         -0.1, 0.0, 0.0, 0, 0, 0, math.pi, 0.0))
    assert pair.truth_xy[1] - start[1] > 0.4  # moved north, astern, pointing south
    assert abs(math.degrees(pair.sim.world.tug_state().yaw_rad[0]) + 90.0) < 10.0


def test_attachment_is_reported_at_once_when_the_tug_touches_the_barge() -> None:
    pair = Pair().guided_armed()
    # tug1 at (-0.6, 3) faces south toward the barge (half beam 0.35 m): go south slowly. Velocity only
    # (3559): with a yaw (2535) Rover would *reverse* because vx < 0 (the quirk of reference §2.3).
    pair.run(40.0, 0.2, lambda: pair.send("set_position_target_global_int", 0, 1, 1, 5, 3559, 0, 0, 0.0,
                                          -0.1, 0.0, 0.0, 0, 0, 0, 0.0, 0.0))
    attached = pair.sim.world.attached[0]
    assert attached
    reports = [(t, m.value) for t, m in pair.inbox if m.get_type() == "NAMED_VALUE_INT" and m.name == "TS_ATTACH"]
    first = next(t for t, value in reports if value == 1)
    before = [t for t, value in reports if value == 0 and t < first]
    assert before and first - before[-1] < 0.5 + 0.05  # sent on the change, not only at the 2 Hz tick
    assert all(value == 1 for t, value in reports if t > first)


def test_config_autopilot_params_reach_every_tug_and_unknown_names_name_the_key() -> None:
    import tomllib

    from tugswarm.config import ConfigError, parse_config

    raw = tomllib.loads((ROOT / "configs" / "demo.toml").read_text())
    raw["sitl"]["autopilot_params"] = [["WP_SPEED", 0.4], ["LOIT_RADIUS", 0.2]]
    sim = Sim.from_config(parse_config(raw, "demo.toml"))
    assert all(ap.p.wp_speed_mps == pytest.approx(0.4) for ap in sim.autopilots[:-1])
    assert sim.autopilots[0].params.get("LOIT_RADIUS") == pytest.approx(0.2)
    assert sim.autopilots[-1].p.wp_speed_mps == pytest.approx(0.5)  # the barge tracker keeps defaults
    raw["sitl"]["autopilot_params"] = [["WP_SPEED", 0.4], ["WP_SPEDD", 0.4]]
    with pytest.raises(ConfigError, match=r"demo.toml: sitl.autopilot_params\[1\]: WP_SPEDD: unknown parameter"):
        Sim.from_config(parse_config(raw, "demo.toml"))
