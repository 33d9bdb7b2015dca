"""Bad input and faults, in the core: each one rejected or turned into a HOLD with a reason, never a bad setpoint."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tugswarm.core import vehicle as vh
from tugswarm.core.commands import PublishKind
from tugswarm.core.events import Liveliness, Received, Tick
from tugswarm.core.laws import LAWS, register_law
from tugswarm.core.messages import FleetCommandKind, Health, TugState
from tugswarm.core.modes import Phase
from tugswarm.core.node import TugCore
from tests.helpers import Loop, ScriptedVehicle, make_config, neighbour_state, published, setpoints

CFG = make_config()


def _approaching(x: float = 0.0, y: float = 3.0, yaw: float = -math.pi / 2, extra=None, config=CFG) -> Loop:  # noqa: ANN001
    loop = Loop(TugCore(config, "tug1"), ScriptedVehicle(config, x, y, yaw=yaw), extra=extra)
    loop.start()
    loop.run(1.0)
    assert loop.core.phase is Phase.APPROACH
    return loop


def _vehicle_commands(commands: list) -> list:
    return [c for c in commands if isinstance(c, (vh.SetMode, vh.Arm, vh.VelocitySetpoint))]


def _all_finite(sps: list[vh.VelocitySetpoint]) -> bool:
    return all(math.isfinite(s.vel_east_mps) and math.isfinite(s.vel_north_mps) for s in sps)


def _assert_held(loop: Loop, out: list, reason: str, health: Health) -> list[vh.VelocitySetpoint]:
    """In FAULT for ``reason``, HOLD requested, and the status says so; returns the moving setpoints sent."""
    assert loop.core.phase is Phase.FAULT
    assert reason in loop.core.reason
    assert loop.core.health & health
    assert vh.SetMode(mode=vh.RoverMode.HOLD) in out or not loop.vehicle.link_up
    moving = [s for s in setpoints(out) if s.vel_east_mps or s.vel_north_mps]
    assert published(out, PublishKind.STATUS)[-1].reason.startswith(reason[:20])
    return moving


def _forge(value, **fields):  # noqa: ANN001, ANN202
    """A value that its constructor would refuse (NaN...), as a buggy or hostile decoder could pass on."""
    for name, bad in fields.items():
        object.__setattr__(value, name, bad)
    return value


# --- NaN, inf, absurd, jumps ------------------------------------------------------------------------


def test_nan_and_inf_cannot_even_be_constructed() -> None:
    with pytest.raises(ValueError, match="vel_north_mps"):
        vh.GlobalPosition(t=0.0, time_boot_s=0.0, lat_deg=38.98, lon_deg=-76.48, alt_m=0.0, relative_alt_m=0.0,
                          vel_north_mps=math.nan, vel_east_mps=0.0, vel_down_mps=0.0, heading_rad=None)
    with pytest.raises(ValueError, match="x_m"):
        neighbour_state(0.0, 1, "tug2", math.inf, 0.0)


@pytest.mark.parametrize("field_name, bad", [("lat_deg", math.nan), ("lon_deg", math.inf), ("vel_east_mps", math.nan)])
def test_forged_non_finite_own_position_is_rejected_and_never_reaches_a_setpoint(field_name: str, bad: float) -> None:
    loop = _approaching()
    before = loop.core.own.estimate(loop.t).position_m.copy()
    loop.feed(_forge(loop.vehicle.position(loop.t), **{field_name: bad}))
    out = loop.run(1.0)
    assert loop.core.counters.get("rejected.own:nan") + loop.core.counters.get("rejected.own:absurd") == 1
    assert _all_finite(setpoints(out)) and setpoints(out)
    assert np.linalg.norm(loop.core.own.estimate(loop.t).position_m - before) < 0.5


def test_a_position_100_km_away_is_rejected() -> None:
    loop = _approaching()
    loop.vehicle.position_offset_m = (100_000.0, 0.0)
    out = loop.run(0.3)
    loop.vehicle.position_offset_m = (0.0, 0.0)
    out += loop.run(0.5)
    assert loop.core.counters.get("rejected.own:absurd") == 3
    assert loop.core.phase is Phase.APPROACH
    assert all(abs(s.vel_east_mps) < 0.05 for s in setpoints(out))  # still heading south to the barge


def test_a_50_m_gps_jump_is_gated_and_counted_and_never_reaches_a_setpoint() -> None:
    loop = _approaching()
    loop.vehicle.position_offset_m = (50.0, 0.0)
    out = loop.run(0.5)  # five jumped fixes, fewer than the reset threshold
    loop.vehicle.position_offset_m = (0.0, 0.0)
    out += loop.run(0.5)
    assert loop.core.counters.get("rejected.own:gated") == 5
    statuses = published(loop.run(1.0), PublishKind.STATUS)
    assert statuses and statuses[-1].rejected == 5
    assert loop.core.phase is Phase.APPROACH
    # Heading south to the barge throughout: the jump (50 m east) never bent a setpoint.
    assert all(abs(s.vel_east_mps) < 0.01 and s.vel_north_mps < 0 for s in setpoints(out))


def test_a_persistent_jump_holds_the_tug_while_positions_are_refused() -> None:
    loop = _approaching()
    loop.vehicle.position_offset_m = (50.0, 0.0)
    out = loop.run(1.5)
    moving = _assert_held(loop, out, "own position rejected (jump)", Health.NO_OWN_FIX)
    assert all(abs(s.vel_east_mps) < 0.01 for s in moving)


# --- zenoh payloads -----------------------------------------------------------------------------------


def test_a_payload_claiming_to_be_this_tug_is_rejected_and_counted() -> None:
    loop = _approaching()
    impostor = neighbour_state(loop.t, 1, "tug1", 0.3, 3.0)
    loop.feed(Received(t=loop.t, message=impostor, key_id="tug1"))
    loop.feed(Received(t=loop.t, message=neighbour_state(loop.t, 2, "tug1", 0.3, 3.0), key_id="tug2"))
    out = loop.run(1.1)
    assert loop.core.counters.get("rejected.neighbour:self") == 1
    assert loop.core.counters.get("rejected.neighbour:key_mismatch") == 1
    assert len(loop.core.neighbours) == 0
    assert published(out, PublishKind.STATUS)[-1].rejected == 2


def test_forged_nan_neighbour_is_rejected() -> None:
    loop = _approaching()
    loop.feed(Received(t=loop.t, message=_forge(neighbour_state(loop.t, 1, "tug2", 0.3, 3.0), x_m=math.nan), key_id="tug2"))
    out = loop.run(0.5)
    assert loop.core.counters.get("rejected.neighbour:absurd") == 1 and len(loop.core.neighbours) == 0
    assert _all_finite(setpoints(out))


def test_duplicates_and_reordered_neighbour_messages_are_dropped() -> None:
    loop = _approaching()
    t = loop.t
    for msg in (neighbour_state(t - 0.2, 5, "tug2", 3.0, 3.0), neighbour_state(t - 0.2, 5, "tug2", 3.0, 3.0),
                neighbour_state(t - 0.3, 4, "tug2", 3.0, 3.0), neighbour_state(t - 0.1, 6, "tug2", 3.0, 3.0)):
        loop.feed(Received(t=t, message=msg, key_id="tug2"))
    c = loop.core.counters
    assert c.get("dropped.neighbour:duplicate") == 1 and c.get("stale.neighbour:out_of_order") == 1
    assert loop.core.neighbours.get("tug2").seq == 6


def test_a_neighbour_restarting_its_seq_is_still_heard() -> None:
    loop = _approaching()
    t = loop.t
    loop.feed(Received(t=t, message=neighbour_state(t - 0.1, 900, "tug2", 3.0, 3.0), key_id="tug2"))
    loop.feed(Received(t=t + 0.1, message=neighbour_state(t, 1, "tug2", 3.0, 3.0), key_id="tug2"))
    assert loop.core.neighbours.get("tug2").seq == 1


# --- staleness -> HOLD with a reason ----------------------------------------------------------------


def test_lost_autopilot_link_faults_and_recovers() -> None:
    loop = _approaching()
    t_lost = loop.t
    loop.vehicle.link_up = False
    out = loop.run(3.5)
    assert loop.core.phase is Phase.FAULT and loop.core.health & Health.LINK_LOST
    assert loop.core.reason.startswith("autopilot link lost")
    assert published(out, PublishKind.STATUS)[-1].health & Health.LINK_LOST
    # Once the link is judged lost nothing more is sent towards it (the autopilot's 3 s timeout stops the boat).
    late = [c for t, c in loop.log if t > t_lost + CFG.timeouts.link_s + 0.05]
    assert _vehicle_commands(late) == []
    loop.vehicle.link_up = True
    loop.run(2.0)
    assert loop.core.phase is Phase.APPROACH


def test_gps_dropout_holds_and_recovers() -> None:
    loop = _approaching()
    loop.vehicle.gps_fix = False
    out = loop.run(0.5)
    _assert_held(loop, out, "GPS has no fix", Health.NO_OWN_FIX)
    assert loop.vehicle.mode == vh.RoverMode.HOLD
    loop.vehicle.gps_fix = True
    out = loop.run(1.0)
    assert loop.core.phase is Phase.APPROACH and vh.SetMode(mode=vh.RoverMode.GUIDED) in out


def test_position_stream_stopping_holds() -> None:
    loop = _approaching()
    loop.vehicle.gps_fix = False
    loop.vehicle.gps = lambda t: None  # type: ignore[assignment]  # the GPS_RAW stream stops too
    orig = loop.vehicle.events
    loop.vehicle.events = lambda t, every, k: [e for e in orig(t, every, k) if e is not None]  # type: ignore[assignment]
    out = loop.run(1.5)
    _assert_held(loop, out, "GPS has no fix", Health.NO_OWN_FIX)


def test_barge_pose_dropout_holds_and_recovers() -> None:
    loop = _approaching()
    loop.barge_up = False
    out = loop.run(2.0)
    _assert_held(loop, out, "barge pose stale", Health.BARGE_STALE)
    loop.barge_up = True
    loop.run(0.5)
    assert loop.core.phase is Phase.APPROACH


def _neighbour_feed(stop_at: float, x: float = 0.9, y: float = 3.0):  # noqa: ANN202
    def extra(t: float, k: int) -> list:
        if t >= stop_at:
            return []
        return [Received(t=t, message=neighbour_state(t, k + 1, "tug2", x, y), key_id="tug2")]
    return extra


def test_a_neighbour_going_silent_within_ds_holds_until_resume() -> None:
    loop = _approaching(extra=_neighbour_feed(stop_at=2.0))
    loop.run(1.0)
    assert loop.core.phase is Phase.APPROACH
    out = loop.run(1.5)
    _assert_held(loop, out, "neighbour tug2 silent within ds", Health.NEIGHBOUR_STALE)
    loop.run(3.0)
    assert loop.core.phase is Phase.FAULT  # it does not come back by itself
    loop.command(FleetCommandKind.RESUME, 2)
    out = loop.run(1.0)
    assert loop.core.phase is Phase.APPROACH
    assert loop.core.control is not None and loop.core.control.neighbours_used == 1  # kept as an obstacle


def test_a_neighbour_whose_liveliness_vanishes_holds_at_once() -> None:
    loop = _approaching(extra=_neighbour_feed(stop_at=1e9))
    loop.run(0.5)
    loop.feed(Liveliness(t=loop.t, role="tug", peer_id="tug2", alive=False))
    loop.extra = None
    loop.run(0.1)
    assert loop.core.phase is Phase.FAULT and "tug2" in loop.core.reason


def test_a_neighbour_going_silent_far_away_changes_nothing() -> None:
    loop = _approaching(extra=_neighbour_feed(stop_at=2.0, x=5.0, y=3.0))
    loop.run(3.0)
    assert loop.core.phase is Phase.APPROACH


def test_loss_and_latency_on_neighbour_messages_stay_safe() -> None:
    # tug2 crosses 0.9 m east of us at 0.1 m/s; 20 % of its messages are lost, the rest arrive 300 ms late.
    rng = np.random.default_rng(20)
    queue: list[tuple[float, TugState]] = []

    def truth(t: float) -> tuple[float, float]:
        return 0.9, 4.0 - 0.1 * t

    def extra(t: float, k: int) -> list:
        x, y = truth(t)
        if rng.random() >= 0.2:
            queue.append((t + 0.3, neighbour_state(t, k + 1, "tug2", x, y, 0.0, -0.1)))
        due = [Received(t=t, message=m, key_id="tug2") for arrive, m in queue if arrive <= t + 1e-9]
        queue[:] = [(a, m) for a, m in queue if a > t + 1e-9]
        return due

    loop = _approaching(extra=extra)
    errors = []
    for _ in range(100):
        loop.step()
        assert loop.core.phase in (Phase.APPROACH, Phase.ATTACHED), loop.core.reason
        fresh = dict(loop.core.neighbours.fresh(loop.t))
        if "tug2" in fresh:
            errors.append(float(np.linalg.norm(fresh["tug2"].position_m - np.array(truth(loop.t)))))
    assert max(errors) < 0.02  # latency compensated: 300 ms at 0.1 m/s would be 3 cm uncompensated
    assert loop.core.counters.total("stale") == 0


# --- a human takes over -----------------------------------------------------------------------------


@pytest.mark.parametrize("what", ["mode", "disarm"])
def test_a_human_mode_change_overrides_for_good(what: str) -> None:
    loop = _approaching()
    loop.run(1.0)
    if what == "mode":
        loop.vehicle.mode = vh.RoverMode.MANUAL
    else:
        loop.vehicle.armed = False
    loop.run(1.1)  # the next heartbeat shows it
    assert loop.core.phase is Phase.OVERRIDDEN
    assert loop.core.reason == ("overridden: mode changed to MANUAL by someone else" if what == "mode" else "overridden: disarmed by someone else")
    n = len(loop.vehicle.received)
    loop.command(FleetCommandKind.RESUME, 2)
    loop.command(FleetCommandKind.ABORT, 3)
    loop.command(FleetCommandKind.START, 4)
    loop.command(FleetCommandKind.HOLD, 5)  # what the launcher sends every tug on its way out
    loop.vehicle.mode = vh.RoverMode.GUIDED
    out = loop.run(5.0)
    assert len(loop.vehicle.received) == n and _vehicle_commands(out) == []
    assert loop.core.phase is Phase.OVERRIDDEN
    assert published(out, PublishKind.STATE)  # still tells the others where it is
    assert published(out, PublishKind.STATUS)[-1].health & Health.OVERRIDDEN


def test_our_own_mode_changes_are_never_mistaken_for_a_human() -> None:
    loop = _approaching()
    for seq, kind in enumerate([FleetCommandKind.HOLD, FleetCommandKind.RESUME] * 3, start=2):
        loop.command(kind, seq)
        loop.run(1.5)
    loop.vehicle.gps_fix = False
    loop.run(1.5)
    loop.vehicle.gps_fix = True
    loop.run(1.5)
    assert loop.core.phase is Phase.APPROACH


class _NanLaw:
    """A law that returns NaN: stands for any numerical failure downstream of the estimates."""

    name = "test-nan"

    def velocities(self, positions, attached, hull, params, groups=None):  # noqa: ANN001, ANN201
        return np.full((len(positions), 2), math.nan)


def test_an_invalid_law_output_is_a_fault_never_a_setpoint() -> None:
    loop = _approaching()
    loop.core.law = _NanLaw()
    out = loop.run(1.0)
    assert loop.core.phase is Phase.FAULT and loop.core.reason == "invalid control output"
    assert loop.core.health & Health.ESTIMATOR
    assert all(s.vel_east_mps == 0.0 and s.vel_north_mps == 0.0 for s in setpoints(out))  # only the stop
    assert vh.SetMode(mode=vh.RoverMode.HOLD) in out


def test_a_law_that_fails_from_the_start_never_starts() -> None:
    if "test-nan" not in LAWS:
        register_law("test-nan", _NanLaw)
    config = make_config(controller__law="test-nan")
    loop = Loop(TugCore(config, "tug1"), ScriptedVehicle(config, 0.0, 3.0, yaw=-math.pi / 2))
    loop.start()
    out = loop.run(2.0)
    assert loop.core.phase is Phase.WAITING and loop.core.reason == "waiting: invalid control output"
    assert _vehicle_commands(out) == []


def test_tugs_beyond_the_comms_range_are_not_heard() -> None:
    config = make_config(radio__comms_range_m=2.5)

    def extra(t: float, k: int) -> list:
        return [Received(t=t, message=neighbour_state(t, k + 1, "tug2", 0.0, 6.0), key_id="tug2"),  # 3 m away
                Received(t=t, message=neighbour_state(t, k + 1, "tug3", 1.5, 3.0), key_id="tug3")]  # 1.5 m away

    loop = _approaching(extra=extra, config=config)
    assert loop.core.neighbours.ids() == ["tug3"]
    assert loop.core.counters.get("dropped.neighbour:out_of_range") >= 10


def test_an_estimate_gone_nan_is_a_fault_not_a_crash_nor_a_setpoint() -> None:
    loop = _approaching()
    assert loop.core.own.track is not None
    loop.core.own.track.ekf.x[0] = math.nan  # whatever corrupted it, the outputs must stay clean
    out = loop.feed(Tick(t=loop.t))  # a tick before the next fix
    assert loop.core.phase is Phase.FAULT and loop.core.reason == "invalid control output"
    assert _all_finite(setpoints(out)) and vh.SetMode(mode=vh.RoverMode.HOLD) in out
    assert published(out, PublishKind.STATE) == []  # a NaN state is not published either
    loop.run(1.0)  # the next fix restarts the own track: it recovers by itself
    assert loop.core.phase is Phase.APPROACH
