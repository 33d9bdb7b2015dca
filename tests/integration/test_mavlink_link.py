"""MavlinkLink + MavlinkSession against a pymavlink (mavutil) fake vehicle in another process.

Real UDP and TCP on 127.0.0.1 between two processes; a serial link over a pseudo-terminal.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator

import pytest

from tugswarm.codec.mavlink import MavlinkSession
from tugswarm.core import vehicle as v
from tugswarm.transport.mavlink_link import LinkAddress, MavlinkLink, parse_address

pytestmark = pytest.mark.integration

SYSID = 5

# A minimal ArduPilot-like vehicle on pymavlink's mavutil: 10 Hz HEARTBEAT + GLOBAL_POSITION_INT,
# DO_SET_MODE / ARM with COMMAND_ACK to the requester, setpoints echoed on stdout.
FAKE_VEHICLE = r"""
import os, sys, time
os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil
addr, sysid, duration = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
m = mavutil.mavlink_connection(addr, source_system=sysid, source_component=1, dialect="ardupilotmega")
print("READY", flush=True)
mode, armed, t0, next_tx = 4, False, time.monotonic(), 0.0
while time.monotonic() - t0 < duration:
    now = time.monotonic()
    if now >= next_tx and (not addr.startswith("tcpin") or m.port is not None):
        base = 1 | (128 if armed else 0) | (8 if mode == 15 else 0)
        m.mav.heartbeat_send(11, 3, base, mode, 4)
        m.mav.global_position_int_send(int((now - t0) * 1000), 389829000, -764841000, 1500, 250, 50, -25, 0, 9000)
        next_tx = now + 0.1
    msg = m.recv_match(blocking=True, timeout=0.02)
    if msg is None:
        continue
    kind = msg.get_type()
    if kind == "COMMAND_LONG":
        result = 0
        if msg.command == 176:
            mode = int(msg.param2)
        elif msg.command == 400:
            armed = msg.param1 == 1
        else:
            result = 3
        m.mav.command_ack_send(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
    elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
        print("SETPOINT", msg.vx, msg.vy, msg.type_mask, round(msg.yaw, 3), flush=True)
    elif kind == "HEARTBEAT":
        print("HEARTBEAT", msg.get_srcSystem(), msg.get_srcComponent(), msg.type, flush=True)
"""


@pytest.fixture
def vehicle() -> Iterator[Callable[[str], subprocess.Popen[str]]]:
    procs: list[subprocess.Popen[str]] = []

    def start(address: str, duration_s: float = 20.0) -> subprocess.Popen[str]:
        env = dict(os.environ, MAVLINK20="1")
        proc = subprocess.Popen([sys.executable, "-c", FAKE_VEHICLE, address, str(SYSID), str(duration_s)],
                                stdout=subprocess.PIPE, text=True, env=env)
        procs.append(proc)
        assert proc.stdout is not None and proc.stdout.readline().strip() == "READY"
        return proc

    yield start
    for proc in procs:
        proc.kill()
        proc.wait(timeout=5)


def _converse(link: MavlinkLink, session: MavlinkSession, timeout_s: float = 8.0) -> list[v.VehicleEvent]:
    """Run a daemon-like loop until the vehicle has switched to GUIDED at our request."""
    events: list[v.VehicleEvent] = []
    asked = done = False
    start = time.monotonic()
    deadline = start + timeout_s
    while time.monotonic() < deadline:
        now = link.clock.now()
        if done and now > start + 1.2:  # and at least one heartbeat went to a known peer
            return events
        for frame in session.on_tick(now):
            link.send(frame)
        for t, data in link.recv():
            events.extend(session.receive(data, t))
        positions = [e for e in events if isinstance(e, v.GlobalPosition)]
        if positions and not asked:
            link.send(session.encode(v.SetMode(mode=v.RoverMode.GUIDED)))
            asked = True
        acks = [e for e in events if isinstance(e, v.CommandAck) and e.command == v.MavCmd.DO_SET_MODE]
        guided = [e for e in events if isinstance(e, v.VehicleHeartbeat) and e.mode == v.RoverMode.GUIDED]
        if acks and guided and not done:
            link.send(session.encode(v.VelocitySetpoint(vel_east_mps=0.5, vel_north_mps=-0.25, yaw_ned_rad=2.0)))
            done = True
        link.wait(0.05)
    raise AssertionError(f"no GUIDED conversation within {timeout_s} s; counters {session.counters} {link.counters}")


def _check(events: list[v.VehicleEvent], proc: subprocess.Popen[str]) -> None:
    pos = next(e for e in events if isinstance(e, v.GlobalPosition))
    assert (pos.lat_deg, pos.lon_deg) == pytest.approx((38.9829, -76.4841), abs=1e-9)
    assert (pos.alt_m, pos.relative_alt_m, pos.vel_north_mps, pos.vel_east_mps) == pytest.approx((1.5, 0.25, 0.5, -0.25))
    assert pos.heading_rad == pytest.approx(1.5707963, abs=1e-6)
    ack = next(e for e in events if isinstance(e, v.CommandAck) and e.command == v.MavCmd.DO_SET_MODE)
    assert ack.accepted
    assert proc.stdout is not None
    lines: list[list[str]] = []
    heartbeat = ["HEARTBEAT", str(SYSID), "191", "18"]  # we identified as an onboard controller
    setpoint = ["SETPOINT", "-0.25", "0.5", "2535", "2.0"]  # vx north, vy east, mask, yaw
    for line in proc.stdout:
        lines.append(line.split())
        if heartbeat in lines and setpoint in lines:
            break


def test_udpout_to_a_udpin_vehicle(vehicle, free_udp_port) -> None:
    port = free_udp_port()
    proc = vehicle(f"udpin:127.0.0.1:{port}")
    with MavlinkLink(f"udpout:127.0.0.1:{port}") as link:
        session = MavlinkSession(vehicle_sysid=SYSID)
        events = _converse(link, session)
        _check(events, proc)
        assert session.counters["dropped"] == 0 and session.counters["rejected"] == 0


def test_udpin_from_a_udpout_vehicle(vehicle, free_udp_port) -> None:
    port = free_udp_port()
    with MavlinkLink(f"udpin:127.0.0.1:{port}") as link:
        assert not link.send(b"x") and link.counters["no_peer"] == 1  # nobody spoke yet
        proc = vehicle(f"udpout:127.0.0.1:{port}")
        session = MavlinkSession(vehicle_sysid=SYSID)
        events = _converse(link, session)
        _check(events, proc)


def test_tcp_client_to_a_tcpin_vehicle(vehicle, free_tcp_port) -> None:
    port = free_tcp_port()
    proc = vehicle(f"tcpin:127.0.0.1:{port}")
    with MavlinkLink(f"tcp:127.0.0.1:{port}") as link:
        session = MavlinkSession(vehicle_sysid=SYSID)
        events = _converse(link, session)
        _check(events, proc)


def test_tcp_reconnects_when_the_server_comes_later(vehicle, free_tcp_port) -> None:
    port = free_tcp_port()
    with MavlinkLink(f"tcp:127.0.0.1:{port}") as link:
        link.recv()
        assert not link.connected
        proc = vehicle(f"tcpin:127.0.0.1:{port}")
        session = MavlinkSession(vehicle_sysid=SYSID)
        events = _converse(link, session, timeout_s=10.0)
        _check(events, proc)
        assert link.counters["reconnects"] >= 1


def test_serial_over_a_pty() -> None:
    master, slave = os.openpty()
    try:
        with MavlinkLink(f"serial:{os.ttyname(slave)}:115200") as link:
            import tty

            tty.setraw(slave)
            session = MavlinkSession(vehicle_sysid=SYSID)
            vehicle_side = MavlinkSession(vehicle_sysid=SYSID, own_compid=1)  # an encoder with compid 1
            os.write(master, vehicle_side.encode(v.Heartbeat()))
            events: list[v.VehicleEvent] = []
            deadline = time.monotonic() + 3.0
            while not events and time.monotonic() < deadline:
                link.wait(0.05)
                for t, data in link.recv():
                    events.extend(session.receive(data, t))
            assert [type(e) for e in events] == [v.VehicleHeartbeat]
            assert events[0].vehicle_type == 18
            assert link.send(session.encode(v.SetMode(mode=4)))
            got = b""
            while len(got) < 12 and time.monotonic() < deadline:
                got += os.read(master, 280)
            assert got[0] == 0xFD and got[7:10] == bytes([76, 0, 0])  # MAVLink 2 COMMAND_LONG
    finally:
        os.close(master)
        os.close(slave)


def test_address_parsing() -> None:
    assert parse_address("udpout:127.0.0.1:14600") == LinkAddress(kind="udpout", host="127.0.0.1", port=14600)
    assert parse_address("udp:0.0.0.0:14550") == LinkAddress(kind="udpin", host="0.0.0.0", port=14550)
    assert parse_address("tcp:localhost:5760") == LinkAddress(kind="tcp", host="localhost", port=5760)
    assert parse_address("/dev/ttyUSB0:57600") == LinkAddress(kind="serial", device="/dev/ttyUSB0", baud=57600)
    assert parse_address("/dev/ttyACM0") == LinkAddress(kind="serial", device="/dev/ttyACM0", baud=57600)
    assert parse_address("serial:/dev/ttyS1:921600").baud == 921600
    for bad in ("udpout:127.0.0.1", "tcp::5760", "udpin:h:99999", "ttyUSB0", "http://x"):
        with pytest.raises(ValueError, match="address"):
            parse_address(bad)
