"""TugCore behaviour against a scripted vehicle: start-up, approach, attach, operator commands, rates, replay."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tugswarm.core import vehicle as vh
from tugswarm.core.commands import LogRecord, PublishKind
from tugswarm.core.events import Received, Tick
from tugswarm.core.messages import FleetCommandKind, Health
from tugswarm.core.modes import Phase
from tugswarm.core.node import TugCore
from tests.helpers import Loop, ScriptedVehicle, fleet_command, make_config, neighbour_state, published, setpoints

CFG = make_config()


def _loop(x: float = 0.0, y: float = 3.0, yaw: float = -math.pi / 2, tug: str = "tug1", **kw) -> Loop:
    return Loop(TugCore(CFG, tug), ScriptedVehicle(CFG, x, y, yaw=yaw, **kw))


def _vehicle_commands(commands: list) -> list:
    return [c for c in commands if isinstance(c, (vh.SetMode, vh.Arm, vh.VelocitySetpoint))]


def test_connecting_until_the_first_heartbeat() -> None:
    core = TugCore(CFG, "tug1")
    assert core.handle(Tick(t=0.0)) and core.phase is Phase.CONNECTING
    assert _vehicle_commands(core.handle(Tick(t=1.0))) == []


def test_never_commands_the_vehicle_before_the_start_command() -> None:
    loop = _loop()
    out = loop.run(5.0)
    assert loop.core.phase is Phase.WAITING
    assert loop.core.reason == "waiting for the start command"
    assert _vehicle_commands(out) == []
    assert loop.vehicle.mode == vh.RoverMode.HOLD and not loop.vehicle.armed
    assert published(out, PublishKind.STATE)  # the others must know where we are all the same


def test_start_sets_guided_then_arms_then_streams_setpoints_at_the_control_rate() -> None:
    loop = _loop()
    loop.run(1.0)
    loop.start()
    out = loop.run(3.0)
    cmds = _vehicle_commands(out)
    assert cmds[0] == vh.SetMode(mode=vh.RoverMode.GUIDED)
    assert cmds[1] == vh.Arm(arm=True)
    assert loop.core.phase is Phase.APPROACH and loop.core.reason == "approaching"
    assert len(setpoints(out)) == 30  # 10 Hz for 3 s
    assert sum(isinstance(c, vh.SetMode) for c in cmds) == 1  # not re-sent once the heartbeat shows it


def test_setpoint_rate_does_not_follow_a_faster_tick() -> None:
    core = TugCore(CFG, "tug1")
    vehicle = ScriptedVehicle(CFG, 0.0, 3.0, yaw=-math.pi / 2)
    loop = Loop(core, vehicle, dt=0.025)  # 40 Hz ticks
    loop.start()
    out = loop.run(2.0)
    assert len(setpoints(out)) == 20


def test_setpoint_heads_where_the_field_points_and_carries_no_yaw_while_moving() -> None:
    loop = _loop(0.0, 3.0, yaw=-math.pi / 2)  # north of the barge, facing south
    loop.start()
    sp = setpoints(loop.run(1.0))[-1]
    assert sp.vel_north_mps < -0.1 and abs(sp.vel_east_mps) < 1e-6
    assert sp.yaw_ned_rad is None  # Rover steers to atan2(east, north): south, forward (control.py)


def test_a_tug_facing_away_turns_on_the_spot_with_an_explicit_heading() -> None:
    loop = _loop(0.0, 3.0, yaw=math.pi / 2)  # facing north, away from the barge
    loop.vehicle.turn_rate_max_radps = 0.0  # frozen helm: the core must keep asking to turn
    loop.start()
    sp = setpoints(loop.run(1.0))[-1]
    assert sp.vel_east_mps == 0.0 and sp.vel_north_mps == 0.0
    assert sp.yaw_ned_rad == pytest.approx(math.pi)  # compass south: never north by accident


def test_approach_reaches_the_hull_then_holds() -> None:
    loop = _loop(0.0, 0.85, yaw=-math.pi / 2)  # 0.25 m clearance
    loop.start()
    out = loop.run(20.0)
    assert loop.core.phase is Phase.ATTACHED
    transitions = [c.text for _, c in loop.log if isinstance(c, LogRecord) and c.kind == "transition"]
    assert any("APPROACH -> ATTACHED" in text for text in transitions)
    # Stop, then HOLD; no setpoint after the stop.
    i = max(k for k, (_, c) in enumerate(loop.log) if isinstance(c, vh.VelocitySetpoint))
    stop = loop.log[i][1]
    assert stop.vel_east_mps == 0.0 and stop.vel_north_mps == 0.0 and stop.yaw_ned_rad is not None
    assert any(c == vh.SetMode(mode=vh.RoverMode.HOLD) for _, c in loop.log[i:])
    assert loop.vehicle.mode == vh.RoverMode.HOLD
    assert loop.core.control is not None and loop.core.control.clearance_m <= CFG.controller.capture_tolerance_m + 1e-3
    assert published(out, PublishKind.STATE)[-1].attached


def test_attachment_report_attaches_at_once_and_a_release_resumes() -> None:
    loop = _loop(0.0, 2.5, yaw=-math.pi / 2)
    loop.start()
    loop.run(2.0)
    assert loop.core.phase is Phase.APPROACH
    loop.vehicle.attached = True
    loop.run(1.0)
    assert loop.core.phase is Phase.ATTACHED and loop.core.reason == "attached (sensor)"
    loop.vehicle.attached = False
    loop.run(1.0)
    assert loop.core.phase is Phase.APPROACH


def test_with_a_sensor_the_capture_tolerance_alone_does_not_attach() -> None:
    loop = _loop(0.0, 0.85, yaw=-math.pi / 2, attached=False)  # the magnet has not caught
    loop.start()
    loop.run(20.0)
    assert loop.core.control is not None and loop.core.control.clearance_m < CFG.controller.capture_tolerance_m
    assert loop.core.phase is Phase.APPROACH  # keeps closing in until the sensor reports the capture
    loop.vehicle.attached = True
    loop.run(1.0)
    assert loop.core.phase is Phase.ATTACHED


def test_operator_hold_and_resume() -> None:
    loop = _loop()
    loop.start()
    loop.run(2.0)
    loop.command(FleetCommandKind.HOLD, 2)
    out = loop.run(2.0)
    assert loop.core.phase is Phase.HOLD and loop.core.reason == "operator hold"
    assert vh.SetMode(mode=vh.RoverMode.HOLD) in out
    assert [s for s in setpoints(out) if s.vel_north_mps != 0.0] == []
    loop.command(FleetCommandKind.RESUME, 3)
    out = loop.run(1.0)
    assert loop.core.phase is Phase.APPROACH and vh.SetMode(mode=vh.RoverMode.GUIDED) in out


def test_abort_holds_disarms_and_needs_a_new_start() -> None:
    loop = _loop()
    loop.start()
    loop.run(2.0)
    loop.command(FleetCommandKind.ABORT, 2)
    out = loop.run(2.0)
    assert loop.core.phase is Phase.WAITING
    assert vh.SetMode(mode=vh.RoverMode.HOLD) in out and vh.Arm(arm=False) in out
    assert not loop.vehicle.armed
    loop.command(FleetCommandKind.RESUME, 3)
    assert loop.core.phase is Phase.WAITING and not setpoints(loop.run(1.0))
    loop.command(FleetCommandKind.START, 4)
    loop.run(1.0)
    assert loop.core.phase is Phase.APPROACH and loop.vehicle.armed


def test_commands_for_another_tug_and_repeats_are_ignored() -> None:
    loop = _loop()
    loop.feed(fleet_command(0.0, 1, FleetCommandKind.START, target="tug2"))
    loop.run(1.0)
    assert loop.core.phase is Phase.WAITING
    loop.feed(fleet_command(1.0, 2, FleetCommandKind.START, target="tug1"))
    loop.run(1.0)
    assert loop.core.phase is Phase.APPROACH
    loop.feed(fleet_command(2.0, 3, FleetCommandKind.HOLD))
    loop.run(0.5)
    loop.feed(fleet_command(2.5, 4, FleetCommandKind.RESUME))
    loop.run(0.5)
    loop.feed(fleet_command(2.0, 3, FleetCommandKind.HOLD))  # the same HOLD again (a re-publication)
    loop.run(0.5)
    assert loop.core.phase is Phase.APPROACH


def test_refused_guided_is_retried_and_reported() -> None:
    loop = _loop(accept_modes=False)
    loop.start()
    out = loop.run(5.0)
    assert sum(c == vh.SetMode(mode=vh.RoverMode.GUIDED) for c in out) == 3  # t = 0, 2, 4 s
    assert loop.core.reason.startswith("autopilot refused DO_SET_MODE")


def test_publishes_state_at_its_rate_and_status_at_its_rate_and_on_change() -> None:
    loop = _loop()
    out = loop.run(3.0)
    states = published(out, PublishKind.STATE)
    statuses = published(out, PublishKind.STATUS)
    assert 29 <= len(states) <= 30  # 10 Hz once the heading is known
    assert [s.seq for s in states] == list(range(1, len(states) + 1))
    assert all(s.tug_id == "tug1" for s in states)
    assert [s.t for s in statuses] == [0.0, 1.0, 2.0]  # 1 Hz (CONNECTING -> WAITING coincides with the first)
    last = statuses[-1]
    assert last.phase.name == "WAITING" and last.health == Health(0) and last.version


def test_neighbours_within_range_shape_the_field() -> None:
    def with_neighbour(t: float, k: int) -> list:
        return [Received(t=t, message=neighbour_state(t, k + 1, "tug2", 0.6, 2.7), key_id="tug2")]

    alone = _loop(0.0, 2.7, yaw=-math.pi / 2)
    crowded = Loop(TugCore(CFG, "tug1"), ScriptedVehicle(CFG, 0.0, 2.7, yaw=-math.pi / 2), extra=with_neighbour)
    for loop in (alone, crowded):
        loop.start()
        loop.run(0.5)
    a, c = alone.core.control, crowded.core.control
    assert a is not None and c is not None
    assert c.field_velocity_mps[0] < a.field_velocity_mps[0] - 1e-3  # pushed west, away from tug2


def _scenario(core: TugCore) -> tuple[list, list]:
    """A run with most of the vocabulary in it; returns (events fed, commands returned)."""
    vehicle = ScriptedVehicle(CFG, 0.5, 2.5, yaw=-2.0)
    fed: list = []

    def extra(t: float, k: int) -> list:
        events = [Received(t=t, message=neighbour_state(t - 0.2, k + 1, "tug2", -1.0 + 0.01 * k, 2.0), key_id="tug2")]
        if k == 20:
            events.append(fleet_command(t, 1, FleetCommandKind.START))
        return events

    loop = Loop(core, vehicle, extra=extra)
    original = loop.feed

    def recording(event):  # noqa: ANN001, ANN202
        fed.append(event)
        return original(event)

    loop.feed = recording  # type: ignore[method-assign]
    loop.run(12.0)
    return fed, [c for _, c in loop.log]


def test_replay_reproduces_every_output_exactly() -> None:
    fed, outputs = _scenario(TugCore(CFG, "tug1"))
    assert setpoints(outputs) and published(outputs, PublishKind.STATE)
    replayed: list = []
    core = TugCore(CFG, "tug1")
    for event in fed:
        replayed += core.handle(event)
    assert replayed == outputs  # dataclass equality: every float bit for bit


def test_a_tick_going_backwards_is_ignored_and_counted() -> None:
    core = TugCore(CFG, "tug1")
    core.handle(Tick(t=5.0))
    assert core.handle(Tick(t=4.0)) == []
    assert core.counters.get("stale.tick:backwards") == 1


def test_unknown_tug_id_is_a_config_error() -> None:
    with pytest.raises(ValueError, match="no tug with id 'tug9'"):
        TugCore(CFG, "tug9")


def test_measurements_alone_never_command() -> None:
    core = TugCore(CFG, "tug1")
    vehicle = ScriptedVehicle(CFG, 0.0, 3.0)
    assert all(core.handle(e) == [] for e in vehicle.events(0.0, every=1, k=0))
    assert np.isfinite(core.own.estimate(0.0).position_m).all()


def test_hold_right_after_start_is_sent_even_before_the_heartbeat_shows_guided() -> None:
    # The last heartbeat still says HOLD, but it predates our GUIDED request: it proves nothing.
    loop = _loop()
    loop.run(1.0)
    loop.start()
    loop.run(0.3)
    assert loop.vehicle.mode == vh.RoverMode.GUIDED and loop.core._hb.mode == vh.RoverMode.HOLD
    loop.command(FleetCommandKind.HOLD, 2)
    out = loop.run(0.2)
    assert vh.SetMode(mode=vh.RoverMode.HOLD) in out
    assert loop.vehicle.mode == vh.RoverMode.HOLD
