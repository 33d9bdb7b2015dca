"""`tugswarm.loop.pump` and `TugCodecs` with the real TugCore and the real codecs."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as ml
from record_support import PAPER_LAW, autopilot_frames, demo_config

from tugswarm.codec import payloads
from tugswarm.core.events import InputDropped, Liveliness, Received, Tick
from tugswarm.core.messages import BargePose, FleetCommand, FleetCommandKind, TugState
from tugswarm.core.vehicle import GlobalPosition, VehicleHeartbeat
from tugswarm.loop import TugCodecs, build, pump
from tugswarm.record import CoreOut, LogOut, MavlinkIn, MavlinkOut, TickIn, ZenohIn, ZenohOut
from tugswarm.record.canonical import canonical_json

CFG = demo_config(*PAPER_LAW)
FLEET = CFG.fleet.name
SYSID = CFG.tug("tug1").sysid


def _vehicle_bytes(i: int) -> bytes:
    """A heartbeat (GUIDED, disarmed) and a position near tug1's start, from the autopilot."""
    mav = ml.MAVLink(None, srcSystem=SYSID, srcComponent=1)
    mav.seq = (2 * i) % 256
    hb = mav.heartbeat_encode(ml.MAV_TYPE_SURFACE_BOAT, ml.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, 4, 3).pack(mav)
    mav.seq = (2 * i + 1) % 256
    lat = round((CFG.origin.lat_deg + 3.0 / 111_000) * 1e7)
    lon = round(CFG.origin.lon_deg * 1e7)
    pos = mav.global_position_int_encode(100 * i, lat, lon, 0, 0, 0, 0, 0, 18000).pack(mav)
    return bytes(hb + pos)


def _inputs(seconds: float = 6.0) -> list:
    barge = BargePose(seq=0, t=0.0, x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=0.0, vy_mps=0.0, yaw_rate_radps=0.0,
                      cov_xx_m2=1e-4, cov_xy_m2=0.0, cov_yy_m2=1e-4, var_yaw_rad2=1e-4)
    out: list = []
    for k in range(round(seconds * 10)):
        t = round(0.1 * k, 9)
        out.append(MavlinkIn(t, _vehicle_bytes(k)))
        pose = BargePose(**{**{f: getattr(barge, f) for f in barge.__dataclass_fields__}, "seq": k, "t": t})
        out.append(ZenohIn(t, payloads.barge_pose_key(FLEET), payloads.encode(pose)))
        if k == 10:
            cmd = FleetCommand(kind=FleetCommandKind.START, seq=1, t=t, issuer="test", target="")
            out.append(ZenohIn(t, payloads.cmd_key(FLEET), payloads.encode(cmd)))
        out.append(TickIn(t))
    return out


def _run(inputs: list) -> list:
    core, codecs = build(CFG, "tug1")
    return list(pump(core, codecs, inputs))


def test_pump_decodes_feeds_and_encodes_every_command() -> None:
    steps = _run(_inputs())
    assert len(steps) == len(_inputs())
    # the MAVLink record decoded to the heartbeat and the position, and nothing came out of them
    assert [type(e) for e in steps[0].events] == [VehicleHeartbeat, GlobalPosition]
    assert steps[0].outputs == ()
    assert [type(e) for e in steps[1].events] == [Received]
    tick = steps[2]
    assert tick.events == (Tick(t=0.0),)
    # the session's own heartbeat (and stream requests) come first, then each command + its encoding
    assert isinstance(tick.outputs[0], MavlinkOut)
    assert ml.MAVLink(None).decode(bytearray(tick.outputs[0].data)).get_type() == "HEARTBEAT"
    kinds = [type(o) for s in steps for o in s.outputs]
    assert CoreOut in kinds and ZenohOut in kinds
    for step in steps:
        outs = list(step.outputs)
        for i, out in enumerate(outs):
            if isinstance(out, CoreOut):
                assert out.canonical == canonical_json(out.command)
                encoded = outs[i + 1]
                assert isinstance(encoded, MavlinkOut | ZenohOut | LogOut)
                if isinstance(encoded, ZenohOut):
                    assert encoded.key == payloads.tug_status_key(FLEET, "tug1") or \
                        encoded.key == payloads.tug_state_key(FLEET, "tug1")
    setpoints = [o for s in steps for o in s.outputs if isinstance(o, CoreOut) and "VelocitySetpoint" in o.canonical]
    assert setpoints, "the started core never commanded"
    assert all(s.input.t == o.t for s in steps for o in s.outputs)  # outputs carry their input's time


def test_two_fresh_cores_on_the_same_records_agree_exactly() -> None:
    a, b = _run(_inputs()), _run(_inputs())
    assert [s.outputs for s in a] == [s.outputs for s in b]
    assert [o.canonical for s in a for o in s.outputs if isinstance(o, CoreOut)] == \
        [o.canonical for s in b for o in s.outputs if isinstance(o, CoreOut)]


def test_a_changed_input_changes_the_outputs() -> None:
    inputs = _inputs()
    shifted = [TickIn(r.t + 1e-3) if isinstance(r, TickIn) and r.t > 3.0 else r for r in inputs]
    assert [s.outputs for s in _run(inputs)] != [s.outputs for s in _run(shifted)]


class _OrderSink:
    def __init__(self) -> None:
        self.calls: list[tuple[str, object]] = []

    def input(self, record: object) -> None:
        self.calls.append(("input", record))

    def outputs(self, step: object) -> None:
        self.calls.append(("outputs", step.input))  # type: ignore[attr-defined]

    def error(self, record: object, exc: BaseException) -> None:
        self.calls.append(("error", record))


def test_the_sink_sees_each_input_before_the_core_and_each_step_after() -> None:
    inputs = _inputs(1.0)
    core, codecs = build(CFG, "tug1")
    sink = _OrderSink()
    it = pump(core, codecs, inputs, sink=sink)
    first = next(it)
    assert sink.calls == [("input", inputs[0]), ("outputs", inputs[0])]  # lazy: nothing read ahead
    assert first.input is inputs[0]
    list(it)
    assert sink.calls == [(kind, r) for r in inputs for kind in ("input", "outputs")]


class ExplodingCore:
    """A test double: a core with a bug (raises on the first tick), to check the pump's error contract."""

    def handle(self, event: object) -> list:
        if isinstance(event, Tick):
            raise ZeroDivisionError("float division by zero")
        return []


def test_a_core_exception_goes_to_the_sink_then_propagates() -> None:
    inputs = _inputs(1.0)
    sink = _OrderSink()
    with pytest.raises(ZeroDivisionError):
        list(pump(ExplodingCore(), TugCodecs(CFG, "tug1"), inputs, sink=sink))
    assert sink.calls[-2:] == [("input", inputs[2]), ("error", inputs[2])]


def _decode(record: object) -> list:
    codecs = TugCodecs(CFG, "tug1")
    events, own = codecs.inbound(record)  # type: ignore[arg-type]
    assert own == []
    return events


def test_zenoh_samples_map_to_core_events_and_garbage_to_input_dropped() -> None:
    state = TugState(tug_id="tug2", seq=1, t=1.0, x_m=1.0, y_m=2.0, vx_mps=0.0, vy_mps=0.0, cov_xx_m2=1e-4,
                     cov_xy_m2=0.0, cov_yy_m2=1e-4, yaw_rad=0.0, phase=2, attached=False)
    good = payloads.encode(state)
    key = payloads.tug_state_key(FLEET, "tug2")
    wire = payloads.decode("tug-state", good)  # float32 fields: not bit-equal to `state`
    assert _decode(ZenohIn(1.0, key, good)) == [Received(t=1.0, message=wire, key_id="tug2")]
    assert _decode(ZenohIn(1.0, key, good[:-3])) == [InputDropped(t=1.0, channel="zenoh", reason="length")]
    assert _decode(ZenohIn(1.0, key, bytes([9]) + good[1:])) == [InputDropped(t=1.0, channel="zenoh", reason="version")]
    assert _decode(ZenohIn(1.0, "tugswarm/other/tug/tug2/state", good)) == \
        [InputDropped(t=1.0, channel="zenoh", reason="fleet")]
    assert _decode(ZenohIn(1.0, f"tugswarm/{FLEET}/nonsense", good)) == [InputDropped(t=1.0, channel="zenoh", reason="key")]
    assert _decode(ZenohIn(1.0, payloads.tug_status_key(FLEET, "tug2"), b"x")) == []  # for the operator
    alive = payloads.alive_key(FLEET, "tug", "tug3")
    assert _decode(ZenohIn(2.0, alive, b"")) == [Liveliness(t=2.0, role="tug", peer_id="tug3", alive=True)]
    assert _decode(ZenohIn(3.0, alive, b"", "delete")) == [Liveliness(t=3.0, role="tug", peer_id="tug3", alive=False)]


def test_bad_mavlink_becomes_input_dropped_and_reaches_the_core_counters() -> None:
    frames = autopilot_frames(4, sysid=SYSID)
    broken = bytearray(frames[1])
    broken[-1] ^= 0xFF  # bad CRC
    other = autopilot_frames(1, sysid=SYSID + 50)[0]
    events = _decode(MavlinkIn(1.0, frames[0] + bytes(broken) + other + frames[2]))
    dropped = [e for e in events if isinstance(e, InputDropped)]
    assert sorted(e.reason for e in dropped) == ["bad_crc", "other_sysid"]
    assert all(e.channel == "mavlink" for e in dropped)
    core, codecs = build(CFG, "tug1")
    list(pump(core, codecs, [MavlinkIn(1.0, bytes(broken) + other)]))
    assert core.counters.total("dropped") == 2


def test_loop_reads_no_clock_and_no_randomness() -> None:
    tree = ast.parse(Path(__file__).resolve().parents[1].joinpath("tugswarm/loop.py").read_text())
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not names & {"time", "random", "datetime", "socket", "threading", "zenoh", "logging"}
