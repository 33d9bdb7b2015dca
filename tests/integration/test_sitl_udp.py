"""``python -m sitl`` as a real subprocess on loopback, driven by pymavlink clients over UDP.

A daemon-like client (sysid = the tug's, compid 191) and a GCS-like client (255/190) share tug 1's
endpoint: GUIDED, arm, velocity setpoints, the tug moves the commanded way, the 3 s setpoint timeout
and the hold afterwards; the barge tracker's endpoint; clean SIGTERM/SIGINT shutdown; a port clash.
"""

from __future__ import annotations

import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import pymap3d  # noqa: E402
import pytest  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from tests.ports import free_block  # noqa: E402

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
SPEED = 2.0


def write_config(tmp_path: Path, base_port: int, stride: int = 10) -> Path:
    text = (ROOT / "configs" / "demo.toml").read_text()
    text, n = re.subn(r"\[sitl\][^\[]*", f"[sitl]\nbase_port = {base_port}\nport_stride = {stride}\n\n", text)
    assert n == 1
    path = tmp_path / "sitl.toml"
    path.write_text(text)
    return path


class SitlProcess:
    def __init__(self, config: Path, *args: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "sitl", str(config), *args], cwd=ROOT,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.banner: list[str] = []
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            self.banner.append(line.rstrip())
            if line.lstrip().startswith("connect:"):
                return
        raise AssertionError(f"SITL did not start: {self.banner}")

    def stop(self, sig: int = signal.SIGTERM) -> tuple[int, str]:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            out, _ = self.proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        return self.proc.returncode, out


@pytest.fixture
def sitl(tmp_path):
    base = free_block(socket.SOCK_DGRAM, 4, 10)
    proc = SitlProcess(write_config(tmp_path, base), "--speed", str(SPEED))
    proc.base = base
    yield proc
    proc.stop()


def connect(port: int, sysid: int, compid: int) -> mavutil.mavfile:
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid,
                                      dialect="ardupilotmega")
    conn.mav.heartbeat_send(18 if compid == 191 else 6, 8, 0, 0, 0)
    return conn


def recv(conn: mavutil.mavfile, kind: str | list[str], timeout: float = 10.0, cond=None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=kind, blocking=True, timeout=0.2)
        if msg is not None and (cond is None or cond(msg)):
            return msg
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)
    raise AssertionError(f"no {kind} within {timeout} s")


def latest(conn: mavutil.mavfile, kind: str, timeout: float = 10.0):
    """The newest ``kind`` with a position fix: what is queued is drained first (a loaded machine queues
    seconds of telemetry, and before the first fix GLOBAL_POSITION_INT carries lat = lon = 0)."""
    last = None
    while (msg := conn.recv_match(type=kind, blocking=False)) is not None:
        last = msg if msg.lat != 0 or msg.lon != 0 else last
    return last if last is not None else recv(conn, kind, timeout, cond=lambda m: m.lat != 0 or m.lon != 0)


def enu_e7(lat_e7: int, lon_e7: int) -> tuple[float, float]:
    x, y, _ = pymap3d.geodetic2enu(lat_e7 * 1e-7, lon_e7 * 1e-7, 0.0, 38.98290, -76.48410, 0.0)
    return float(x), float(y)


def enu(msg) -> tuple[float, float]:
    return enu_e7(msg.lat, msg.lon)


def test_banner_lists_every_endpoint_with_the_port_formula(sitl) -> None:
    text = "\n".join(sitl.banner)
    for i, name in enumerate(["tug1", "tug2", "tug3", "barge-tracker"]):
        assert re.search(rf"{name}\s+sysid \d+\s+udp 127\.0\.0\.1:{sitl.base + 10 * i}\b", text), text


def test_guided_velocity_drives_the_tug_then_the_timeout_holds_it(sitl) -> None:
    daemon = connect(sitl.base, 1, 191)
    gcs = connect(sitl.base, 255, 190)
    hb = recv(daemon, "HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1)
    assert (hb.type, hb.autopilot) == (11, 3)
    recv(daemon, "HEARTBEAT", timeout=15, cond=lambda m: m.custom_mode == 4)  # booted into HOLD
    daemon.mav.command_long_send(1, 1, 176, 0, 1, 15, 0, 0, 0, 0, 0)
    ack = recv(daemon, "COMMAND_ACK", cond=lambda m: m.command == 176)
    assert (ack.result, ack.target_system, ack.target_component) == (0, 1, 191)
    daemon.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    assert recv(daemon, "COMMAND_ACK", cond=lambda m: m.command == 400).result == 0
    start = enu(latest(gcs, "GLOBAL_POSITION_INT"))  # tug1 starts at (-0.6, 3) facing south
    t_end = time.monotonic() + 8.0 / SPEED
    while time.monotonic() < t_end:  # 0.3 m/s east, heading east (mask 2535)
        daemon.mav.set_position_target_local_ned_send(0, 1, 1, 1, 2535, 0, 0, 0, 0.0, 0.3, 0, 0, 0, 0, math.pi / 2, 0)
        daemon.recv_match(blocking=True, timeout=0.1)
        gcs.recv_match(blocking=False)
    daemon.mav.set_position_target_local_ned_send(0, 1, 1, 1, 2535, 0, 0, 0, 0.0, 0.3, 0, 0, 0, 0, math.pi / 2, 0)
    moved = enu(latest(gcs, "GLOBAL_POSITION_INT"))
    assert moved[0] - start[0] > 0.8  # east
    assert abs(moved[1] - start[1]) < 0.8
    text = recv(gcs, "STATUSTEXT", timeout=8.0 / SPEED + 5, cond=lambda m: "target not received" in m.text)
    assert text.text == "target not received last 3secs, stopping"
    assert not [m for m in _drain(gcs) if m.get_type() == "COMMAND_ACK"]  # acks went to the daemon only
    time.sleep(3.0 / SPEED)  # let it settle into loiter
    held = enu(latest(gcs, "GLOBAL_POSITION_INT"))
    time.sleep(6.0 / SPEED)
    later = enu(latest(gcs, "GLOBAL_POSITION_INT"))
    assert math.dist(held, later) < 0.5  # holding station (loiter radius 0.3 m)
    target = recv(gcs, "POSITION_TARGET_GLOBAL_INT")  # a loitering boat reports its loiter point
    assert math.dist(enu_e7(target.lat_int, target.lon_int), later) < 0.6


def _drain(conn: mavutil.mavfile) -> list:
    out = []
    while (msg := conn.recv_match(blocking=False)) is not None:
        out.append(msg)
    return out


def test_barge_tracker_endpoint_streams_pose_and_never_arms(sitl) -> None:
    bridge = connect(sitl.base + 30, 200, 191)
    hb = recv(bridge, "HEARTBEAT", timeout=15, cond=lambda m: m.custom_mode == 4)
    assert (hb.type, hb.autopilot, hb.base_mode, hb.get_srcSystem()) == (11, 3, 1, 200)
    pos = recv(bridge, "GLOBAL_POSITION_INT")
    assert math.hypot(*enu(pos)) < 0.2 and abs(pos.hdg - 9000) < 300  # barge at (0, 0) facing east
    assert recv(bridge, "ATTITUDE").yaw == pytest.approx(math.pi / 2, abs=0.05)
    assert recv(bridge, "GPS_RAW_INT").fix_type == 3
    bridge.mav.command_long_send(200, 1, 400, 0, 1, 2989, 0, 0, 0, 0, 0)
    assert recv(bridge, "COMMAND_ACK", cond=lambda m: m.command == 400).result == 4


def test_sigint_stops_cleanly_with_counters(tmp_path) -> None:
    base = free_block(socket.SOCK_DGRAM, 4, 10)
    proc = SitlProcess(write_config(tmp_path, base))
    conn = connect(base, 255, 190)
    recv(conn, "HEARTBEAT")
    conn.write(b"garbage that is not mavlink")
    bad = bytearray(conn.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(conn.mav))
    bad[-1] ^= 0xFF
    conn.write(bytes(bad))
    time.sleep(0.3)
    code, out = proc.stop(signal.SIGINT)
    assert code == 0, out
    assert "stopped at sim t=" in out, out
    assert re.search(r"tug1\s+rx \d+ pkts \(bad crc [1-9]\d*, malformed [1-9]\d*,.*\), 0 commands", out), out


def test_a_port_in_use_is_a_clear_error(tmp_path) -> None:
    base = free_block(socket.SOCK_DGRAM, 4, 10)
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", base + 10))
    try:
        proc = subprocess.run([sys.executable, "-m", "sitl", str(write_config(tmp_path, base))], cwd=ROOT,
                              capture_output=True, text=True, timeout=60)
    finally:
        blocker.close()
    assert proc.returncode == 2
    assert f"tug2: cannot bind UDP 127.0.0.1:{base + 10}" in proc.stderr
