"""Benchmark: the wire layer (MAVLink codec, zenoh payloads, zenoh bus), each against a baseline.

Every figure is a median (p50) and p99 over many runs, next to a baseline measured in the same run,
so numbers from this shared 2-core machine can be compared with others:

- ``mavlink receive``: `MavlinkSession.receive` of one GLOBAL_POSITION_INT frame (parse, filter,
  convert, validate, build the event); baseline: pymavlink's ``parse_buffer`` alone.
- ``mavlink encode``: `MavlinkSession.encode(VelocitySetpoint)`; baseline: pymavlink encode + pack.
- ``payload encode/decode`` per kind; baseline: ``struct.unpack`` of the same bytes.
- ``zenoh one-way``: a child process publishes a monotonic stamp at 50 Hz; this process drains a
  `ZenohBus` ring every 1 ms (peer to peer, and client -> router -> client); baseline: the same
  stamp sent over a loopback UDP socket.
- ``liveliness``: DELETE seen after SIGKILL of a peer, 5 trials.

Run: ``python bench/bench_wire.py`` (about 30 s).
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import signal  # noqa: E402
import socket  # noqa: E402
import struct  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as ml  # noqa: E402

from tugswarm.codec import payloads  # noqa: E402
from tugswarm.codec.mavlink import MavlinkSession  # noqa: E402
from tugswarm.core import messages as m  # noqa: E402
from tugswarm.core.vehicle import VelocitySetpoint  # noqa: E402
from tugswarm.transport.zenoh_bus import ZenohBus  # noqa: E402


def _stats(samples: list[float]) -> str:
    a = np.asarray(samples) * 1e6
    return f"p50 {np.percentile(a, 50):8.2f} us  p99 {np.percentile(a, 99):8.2f} us"


def _time(fn: Callable[[], object], n: int = 5000) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def bench_codecs() -> None:
    veh = ml.MAVLink(None, srcSystem=3, srcComponent=1)
    frame = veh.global_position_int_encode(1234, 389829000, -764841000, 1000, 0, 150, -20, 0, 9000).pack(veh)
    session = MavlinkSession(vehicle_sysid=3)
    raw = ml.MAVLink(None)
    raw.robust_parsing = True
    print("mavlink receive  ", _stats(_time(lambda: session.receive(frame, 1.0))),
          "| baseline parse_buffer", _stats(_time(lambda: raw.parse_buffer(frame))))
    sp = VelocitySetpoint(vel_east_mps=0.3, vel_north_mps=-0.1, yaw_ned_rad=2.0)
    print("mavlink encode   ", _stats(_time(lambda: session.encode(sp))),
          "| baseline encode+pack ", _stats(_time(lambda: raw.set_position_target_global_int_encode(
              0, 3, 1, 5, 2535, 0, 0, 0.0, -0.1, 0.3, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0).pack(raw))))
    samples = [
        m.TugState(tug_id="tug1", seq=1, t=1.0, x_m=1.0, y_m=2.0, vx_mps=0.1, vy_mps=0.0, cov_xx_m2=0.1,
                   cov_xy_m2=0.0, cov_yy_m2=0.1, yaw_rad=0.5, phase=m.Phase.APPROACH, attached=False),
        m.BargePose(seq=1, t=1.0, x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=0.0, vy_mps=0.0, yaw_rate_radps=0.0,
                    cov_xx_m2=0.1, cov_xy_m2=0.0, cov_yy_m2=0.1, var_yaw_rad2=0.01),
        m.TugStatus(tug_id="tug1", seq=1, t=1.0, phase=m.Phase.HOLD, health=m.Health.BARGE_STALE,
                    reason="barge pose stale", dropped=0, rejected=0, stale=0, version="0.1.0"),
        m.SimClock(seq=1, sim_time_s=1.0, speed_factor=1.0),
    ]
    for msg in samples:
        kind, data = payloads.kind_of(msg), payloads.encode(msg)
        layout = struct.Struct(f"<{len(data)}B")
        print(f"payload {kind:11s}", len(data), "B  encode", _stats(_time(lambda: payloads.encode(msg))),
              "  decode", _stats(_time(lambda: payloads.decode(kind, data))),
              "| baseline unpack", _stats(_time(lambda: layout.unpack(data))))


PUBLISHER = r"""
import struct, sys, time
from tugswarm.transport.zenoh_bus import ZenohBus
mode, ep, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
with ZenohBus.open(mode, connect=[ep], retry_s=5.0) as bus:
    pub = bus.declare_publisher("bench/stamp")
    print("READY", flush=True)
    sys.stdin.readline()
    for i in range(n):
        pub.put(struct.pack("<d", time.monotonic()))
        time.sleep(0.02)
"""

UDP_SENDER = r"""
import socket, struct, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
print("READY", flush=True)
sys.stdin.readline()
for i in range(int(sys.argv[2])):
    s.sendto(struct.pack("<d", time.monotonic()), ("127.0.0.1", int(sys.argv[1])))
    time.sleep(0.02)
"""


def _child(code: str, *args: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, "-c", code, *args], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "READY"
    return proc


def _zenoh_one_way(topology: str, n: int = 300) -> list[float]:
    ep = f"tcp/127.0.0.1:{_free_port()}"
    router = None
    if topology == "peer":
        bus = ZenohBus.open("peer", listen=[ep])
        mode = "peer"
    else:
        router = subprocess.Popen([sys.executable, "-m", "tugswarm.router", "--listen", ep], stdout=subprocess.PIPE,
                                  text=True)
        assert router.stdout is not None and router.stdout.readline().strip() == "READY"
        bus = ZenohBus.open("client", connect=[ep])
        mode = "client"
    try:
        bus.subscribe("bench/stamp")
        pub = _child(PUBLISHER, mode, ep, str(n))
        time.sleep(0.5)
        assert pub.stdin is not None
        pub.stdin.write("go\n")
        pub.stdin.flush()
        lat: list[float] = []
        deadline = time.monotonic() + n * 0.02 + 5
        while len(lat) < n and time.monotonic() < deadline:
            for s in bus.poll():
                lat.append(time.monotonic() - struct.unpack("<d", s.payload)[0])
            time.sleep(0.001)
        pub.wait(timeout=10)
        return lat
    finally:
        bus.close()
        if router is not None:
            router.send_signal(signal.SIGTERM)
            router.wait(timeout=5)


def _udp_one_way(n: int = 300) -> list[float]:
    port = _free_port(socket.SOCK_DGRAM)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.setblocking(False)
    sender = _child(UDP_SENDER, str(port), str(n))
    assert sender.stdin is not None
    sender.stdin.write("go\n")
    sender.stdin.flush()
    lat: list[float] = []
    deadline = time.monotonic() + n * 0.02 + 5
    while len(lat) < n and time.monotonic() < deadline:
        try:
            while True:
                lat.append(time.monotonic() - struct.unpack("<d", sock.recv(64))[0])
        except BlockingIOError:
            pass
        time.sleep(0.001)
    sender.wait(timeout=10)
    sock.close()
    return lat


TOKEN = r"""
import sys, time
from tugswarm.transport.zenoh_bus import ZenohBus
with ZenohBus.open("peer", connect=[sys.argv[1]]) as bus:
    bus.declare_token("bench/alive/child")
    print("READY", flush=True)
    while True:
        time.sleep(0.1)
"""


def _liveliness(trials: int = 5) -> list[float]:
    out = []
    for _ in range(trials):
        ep = f"tcp/127.0.0.1:{_free_port()}"
        with ZenohBus.open("peer", listen=[ep]) as bus:
            bus.watch("bench/alive/*")
            child = _child(TOKEN, ep)
            while not any(p.alive for p in bus.poll_presence()):
                time.sleep(0.005)
            t0 = time.monotonic()
            child.kill()
            while not any(not p.alive for p in bus.poll_presence()):
                time.sleep(0.001)
            out.append(time.monotonic() - t0)
            child.wait()
    return out


def main() -> int:
    bench_codecs()
    print("zenoh one-way peer  ", _stats(_zenoh_one_way("peer")))
    print("zenoh one-way router", _stats(_zenoh_one_way("router")))
    print("baseline UDP one-way", _stats(_udp_one_way()), "(same 1 ms drain loop)")
    print("liveliness DELETE after SIGKILL", _stats(_liveliness()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
