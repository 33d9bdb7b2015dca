"""Tug daemon benchmarks, real processes on loopback: latency, memory, CPU, real time with 20 daemons.

    OPENBLAS_NUM_THREADS=1 python bench/bench_daemon.py [--latency-s 60] [--laws paper,capture] [--neighbours 19]
        [--fleet-s 30] [--tugs 20] [--fleet-law capture] [--sitl-nice N] [--skip-latency] [--skip-fleet]
        [--keep DIR] [--profile] [--smaps]

1. **Position in -> setpoint out** (one daemon per law, ``--clock monotonic``): this process plays
   the autopilot over UDP (HEARTBEAT, GLOBAL_POSITION_INT / ATTITUDE at 10 Hz, GPS_RAW_INT at 5 Hz,
   acks for mode and arm), the barge bridge on zenoh (a stationary barge, 10 Hz) and ``--neighbours``
   other tugs (their states at 10 Hz: six inside ds, the rest heard but outside the field), starts
   the fleet, and times each SET_POSITION_TARGET_GLOBAL_INT against the newest GLOBAL_POSITION_INT
   sent before it (one monotonic clock for both processes). Baseline in the same run: a minimal
   pymavlink process that answers each position with a setpoint at once (the loopback + Python
   floor). Also: the daemon's CPU (% of one core) and RSS/PSS/USS over the run, the "tick wait"
   (newest position received -> its tick, from the daemon's own mission log), and the CPU of each
   pump step, re-running the daemon's own log in this process (`step_costs`).
2. **A fleet of ``--tugs`` daemons** in a star through one router, against the SITL (``--zenoh``,
   paced at real time): every daemon hears the other 19 at 10 Hz. After the start, over
   ``--fleet-s``: CPU per process (``/proc/<pid>/stat``, % of one core), time its threads waited for
   a CPU (``schedstat``), memory (``smaps_rollup``: RSS, PSS, USS), how busy the whole machine was
   and how much of it was other people's work (``/proc/stat``), each daemon's state rate seen on
   zenoh, and the SITL's speed over the window (its truth messages: sim seconds per wall second).
   ``--sitl-nice -10`` (root) keeps the SITL's single thread in real time on a machine others load.

Prints tables with medians. The machine is shared: the load average is printed with the results.
Figures and how to read them: docs/daemon.md, "Performance".
"""

from __future__ import annotations

import argparse
import math
import os
import re
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as ml  # noqa: E402

from tests.integration.fleet_procs import ENV, free_block, with_law  # noqa: E402

CLK_TCK = os.sysconf("SC_CLK_TCK")


# ----------------------------------------------------------------------------- /proc


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime + stime


def runqueue_seconds(pid: int) -> float:
    """Seconds the process's threads have waited on a run queue (ready, no CPU free): /proc/.../schedstat."""
    total = 0.0
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            total += int((task / "schedstat").read_text().split()[1]) / 1e9
        except (OSError, IndexError, ValueError):
            continue  # a thread that just ended
    return total


def memory_mb(pid: int) -> dict[str, float]:
    values = {}
    for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].endswith(":") and parts[1].isdigit():
            values[parts[0][:-1]] = int(parts[1]) / 1024
    return {"rss": values.get("Rss", 0.0), "pss": values.get("Pss", 0.0),
            "uss": values.get("Private_Clean", 0.0) + values.get("Private_Dirty", 0.0)}


def mappings_mb(pid: int) -> dict[str, tuple[float, float, float]]:
    """Resident memory by what is mapped (``/proc/PID/smaps``): name -> (RSS, PSS, anonymous) MB, summed over
    the mappings of one file (libraries: every segment) or kind ([heap], [stack], anonymous)."""
    out: dict[str, list[float]] = {}
    name = "?"
    for line in Path(f"/proc/{pid}/smaps").read_text().splitlines():
        parts = line.split()
        if parts and "-" in parts[0] and not parts[0].endswith(":"):
            name = parts[5] if len(parts) > 5 else "[anonymous]"
            name = name.rsplit("/", 1)[-1] if name.startswith("/") else name
            out.setdefault(name, [0.0, 0.0, 0.0])
        elif parts and parts[0] in ("Rss:", "Pss:", "Anonymous:"):
            out[name][("Rss:", "Pss:", "Anonymous:").index(parts[0])] += int(parts[1]) / 1024
    return {k: (v[0], v[1], v[2]) for k, v in out.items()}


def print_mappings(label: str, maps: dict[str, tuple[float, float, float]], top: int = 25) -> None:
    total = [sum(v[i] for v in maps.values()) for i in range(3)]
    print(f"{label}: resident by mapping (smaps), RSS {total[0]:.1f} MB (anonymous {total[2]:.1f}), PSS {total[1]:.1f} MB")
    print("| mapping | RSS MB | PSS MB | anonymous MB |\n| --- | --- | --- | --- |")
    for name, (rss, pss, anon) in sorted(maps.items(), key=lambda kv: -kv[1][0])[:top]:
        print(f"| {name} | {rss:.2f} | {pss:.2f} | {anon:.2f} |")


def pct(a: np.ndarray, q: float) -> float:
    return float(np.percentile(a, q)) if len(a) else float("nan")


# ----------------------------------------------------------------------------- configs


def write_demo_one_tug(tmp: Path, law: str) -> Path:
    text = with_law((ROOT / "configs" / "demo.toml").read_text(), law)
    udp = free_block(socket.SOCK_DGRAM, 2, 10)
    tcp = free_block(socket.SOCK_STREAM, 4)
    text = re.sub(r"\[sitl\][^\[]*", f"[sitl]\nbase_port = {udp}\nport_stride = 10\n\n", text)
    text = re.sub(r"\[zenoh\][^\[]*", f'[zenoh]\ntopology = "peer"\nbase_port = {tcp}\n\n', text)
    tug = '[[tugs]]\nid = "tug1"\nsysid = 1\nstart_xy_m = [0.0, 2.0]\nstart_yaw_deg = -90.0\n'
    text = re.sub(r"\[\[tugs\]\].*?(?=\n\[(?!\[))", tug, text, count=1, flags=re.S)
    path = tmp / f"one-{law}.toml"
    path.write_text(text)
    return path


def write_ring(tmp: Path, n: int, law: str = "capture") -> Path:
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "make_ring_config.py"), "bench", str(n), "4.5", "4.0",
                          "1.5", "8.0"], capture_output=True, text=True, check=True).stdout
    udp = free_block(socket.SOCK_DGRAM, n + 1, 10)
    tcp = free_block(socket.SOCK_STREAM, 1)
    out = re.sub(r"\[sitl\][^\[]*", f"[sitl]\nbase_port = {udp}\nport_stride = 10\n\n", out)
    out = re.sub(r"\[zenoh\][^\[]*", f'[zenoh]\ntopology = "star"\nbase_port = {tcp}\n\n', out)
    out = out.replace('law = "paper"', f'law = "{law}"')
    path = tmp / f"ring{n}.toml"
    path.write_text(out)
    return path


# ----------------------------------------------------------------------------- 1. latency


class FakeAutopilot:
    """Enough of an ArduPilot Rover for a tug daemon: identity, streams, mode/arm acks, a fixed pose."""

    def __init__(self, port: int, sysid: int, lat: float, lon: float) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.mav = ml.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.rx = ml.MAVLink(None)
        self.rx.robust_parsing = True
        self.peer: tuple[str, int] | None = None
        self.mode, self.armed = 4, False
        self.lat, self.lon = lat, lon
        self.boot = time.monotonic()
        self.sent_position: list[float] = []
        self.setpoints: list[float] = []

    def _send(self, msg) -> float:
        if self.peer is None:
            return math.nan
        self.sock.sendto(msg.pack(self.mav), self.peer)
        return time.monotonic()

    def heartbeat(self) -> None:
        base = 1 | (128 if self.armed else 0) | (8 if self.mode == 15 else 0)
        self._send(self.mav.heartbeat_encode(11, 3, base, self.mode, 4))

    def position(self) -> None:
        ms = int((time.monotonic() - self.boot) * 1000)
        self._send(self.mav.attitude_encode(ms, 0.0, 0.0, math.pi, 0.0, 0.0, 0.0))  # heading south
        t = self._send(self.mav.global_position_int_encode(ms, int(self.lat * 1e7), int(self.lon * 1e7), 0, 0, 0, 0, 0,
                                                            18000))
        if not math.isnan(t):
            self.sent_position.append(t)

    def gps(self) -> None:
        ms = int((time.monotonic() - self.boot) * 1000)
        self._send(self.mav.gps_raw_int_encode(ms * 1000, 3, int(self.lat * 1e7), int(self.lon * 1e7), 0, 80, 100, 0,
                                               0, 12, 0, 20, 50, 0, 0))

    def drain(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            t = time.monotonic()
            self.peer = addr
            for msg in self.rx.parse_buffer(data) or []:
                kind = msg.get_type()
                if kind == "SET_POSITION_TARGET_GLOBAL_INT":
                    self.setpoints.append(t)
                elif kind == "COMMAND_LONG":
                    if msg.command == 176:
                        self.mode = int(msg.param2)
                    elif msg.command == 400:
                        self.armed = msg.param1 == 1.0
                    self._send(self.mav.command_ack_encode(msg.command, 0, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _wait_until(self, t: float) -> None:
        while (wait := t - time.monotonic()) > 0:
            select.select([self.sock], [], [], wait)
            self.drain()  # right when a datagram arrives: its time is the arrival time
        self.drain()

    def run(self, seconds: float, on_tick=None) -> None:
        """Telemetry at 10 Hz; ``on_tick`` (the zenoh side) runs half a period after each position, so
        this process is free, waiting on the socket, while the daemon answers."""
        t0 = time.monotonic()
        k = 0
        while time.monotonic() - t0 < seconds:
            due = t0 + k * 0.1
            self._wait_until(due)
            if k % 10 == 0:
                self.heartbeat()
            if k % 2 == 0:
                self.gps()
            self.position()
            if on_tick is not None:
                self._wait_until(due + 0.05)
                on_tick()
            k += 1

    def latencies(self) -> np.ndarray:
        """Per setpoint: its arrival minus the newest position sent before it [s]."""
        sent = np.array(self.sent_position)
        out = []
        for t in self.setpoints:
            i = np.searchsorted(sent, t) - 1
            if i >= 0:
                out.append(t - sent[i])
        return np.array(out)


ECHO = r"""
import os, socket, sys, time
os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as ml
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.settimeout(0.5)
mav, rx = ml.MAVLink(None, srcSystem=1, srcComponent=191), ml.MAVLink(None)
port = int(sys.argv[1]); s.sendto(mav.heartbeat_encode(18, 8, 0, 0, 4).pack(mav), ("127.0.0.1", port))
end = time.monotonic() + float(sys.argv[2])
while time.monotonic() < end:
    try:
        data, addr = s.recvfrom(65535)
    except socket.timeout:
        s.sendto(mav.heartbeat_encode(18, 8, 0, 0, 4).pack(mav), ("127.0.0.1", port)); continue
    for m in rx.parse_buffer(data) or []:
        if m.get_type() == "GLOBAL_POSITION_INT":
            sp = mav.set_position_target_global_int_encode(0, 1, 1, 5, 3559, m.lat, m.lon, 0, 0.1, 0.0, 0, 0, 0, 0, 0, 0)
            s.sendto(sp.pack(mav), addr)
"""


def _niced(nice: int):
    return (lambda: os.nice(nice)) if nice else None


def bench_latency(tmp: Path, seconds: float, law: str, nice: int = 0, neighbours: int = 0,
                  profile: bool = False, smaps: bool = False) -> dict[str, np.ndarray]:
    from tugswarm.codec import payloads
    from tugswarm.config import load_config
    from tugswarm.core.frames import enu_to_geodetic
    from tugswarm.core.messages import BargePose, FleetCommand, FleetCommandKind, Phase, TugState
    from tugswarm.transport.zenoh_bus import ZenohBus
    from tugswarm.zenoh_plan import plan

    cfg_path = write_demo_one_tug(tmp, law)
    cfg = load_config(cfg_path)
    lat, lon = enu_to_geodetic(0.0, 2.0, cfg.origin)
    port = cfg.sitl.port(0)
    results: dict[str, np.ndarray] = {}

    # Baseline: the minimal echo.
    ap = FakeAutopilot(port, 1, lat, lon)
    echo = subprocess.Popen([sys.executable, "-c", ECHO, str(port), str(min(seconds, 20.0) + 3)], env=ENV,
                            preexec_fn=_niced(nice))
    try:
        ap.run(min(seconds, 20.0) + 2)
    finally:
        echo.wait(10)
        ap.sock.close()
    results["baseline (pymavlink echo)"] = ap.latencies()[10:]

    # The daemon.
    ap = FakeAutopilot(port, 1, lat, lon)
    p = plan(cfg, "operator")
    bus = ZenohBus.open(p.mode, p.listen, p.connect, p.lease_ms)
    log_dir = tmp / f"latency-run-{law}"
    prof = ["-m", "cProfile", "-o", str(tmp / f"daemon-{law}.prof")] if profile else []
    daemon = subprocess.Popen([sys.executable, *prof, "-m", "tugswarm.cli", "tug", str(cfg_path), "--id", "tug1",
                               "--log-dir", str(log_dir)], cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL,
                              stderr=(tmp / "latency-daemon.err").open("w"), preexec_fn=_niced(nice))
    fleet = cfg.fleet.name
    seq = [0]
    # Synthetic neighbours (this process publishes their states at 10 Hz): the first six on a 1.2 m circle
    # around the tug (inside ds: they enter its field), the others 3-6 m away (heard, outside the field).
    ring = [(1.2 if k < 6 else 3.0 + 0.2 * k, 2 * math.pi * k / max(neighbours, 1)) for k in range(neighbours)]
    spots = [(r * math.cos(a), 2.0 + r * math.sin(a)) for r, a in ring]
    spots = [(x, y) if math.hypot(x, y) > 1.6 else (x, y + 1.5) for x, y in spots]  # keep off the barge

    def barge() -> None:
        seq[0] += 1
        pose = BargePose(seq=seq[0], t=time.monotonic(), x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=0.0, vy_mps=0.0,
                         yaw_rate_radps=0.0, cov_xx_m2=1e-4, cov_xy_m2=0.0, cov_yy_m2=1e-4, var_yaw_rad2=1e-4)
        bus.put(payloads.barge_pose_key(fleet), payloads.encode(pose))
        for k, (x, y) in enumerate(spots):
            state = TugState(tug_id=f"n{k + 1}", seq=seq[0], t=time.monotonic(), x_m=x, y_m=y, vx_mps=0.0, vy_mps=0.0,
                             cov_xx_m2=1e-3, cov_xy_m2=0.0, cov_yy_m2=1e-3, yaw_rad=0.0, phase=Phase.APPROACH,
                             attached=False)
            bus.put(payloads.tug_state_key(fleet, f"n{k + 1}"), payloads.encode(state))
        if seq[0] % 10 == 0:  # START, repeated (each tug acts on an (issuer, t, seq) once)
            cmd = FleetCommand(kind=FleetCommandKind.START, seq=1, t=1.0, issuer="bench")
            bus.put(payloads.cmd_key(fleet), payloads.encode(cmd))

    try:
        deadline = time.monotonic() + 120.0  # import, open, link up, start, GUIDED + armed
        while len(ap.setpoints) < 20 and time.monotonic() < deadline:
            ap.run(1.0, on_tick=barge)
        if not ap.setpoints:
            raise RuntimeError(f"the daemon sent no setpoint; stderr:\n{(tmp / 'latency-daemon.err').read_text()[-2000:]}")
        ap.sent_position.clear()
        ap.setpoints.clear()
        cpu0, w0 = cpu_seconds(daemon.pid), time.monotonic()
        ap.run(seconds, on_tick=barge)
        results["daemon CPU %"] = np.array([100 * (cpu_seconds(daemon.pid) - cpu0) / (time.monotonic() - w0)])
        results["daemon setpoint rate Hz"] = np.array([len(ap.setpoints) / seconds])
        results["daemon mem"] = np.array(list(memory_mb(daemon.pid).values()))
        if smaps:
            print_mappings(f"daemon (law {law!r}, pid {daemon.pid}, {len(list(Path(f'/proc/{daemon.pid}/task').iterdir()))} "
                           f"threads)", mappings_mb(daemon.pid))
            (tmp / f"daemon-{law}.smaps").write_text(Path(f"/proc/{daemon.pid}/smaps").read_text())
    finally:
        daemon.send_signal(signal.SIGTERM)
        daemon.wait(20)
        bus.close()
        ap.sock.close()
    results["tug daemon"] = ap.latencies()
    mission = log_dir / "tugs" / "tug1" / "mission.mcap"
    results["tick wait"] = tick_wait(mission, n_last=len(results["tug daemon"]))
    results.update({f"cpu {k}": v for k, v in step_costs(mission, tmp).items()})
    return results


def tick_wait(mission: Path, n_last: int) -> np.ndarray:
    """From the daemon's own log: for each setpoint, its tick's time minus the newest position's receive time [s]
    (the scheduler's share of the latency; the rest is the OS delivering the datagram and the step's work)."""
    from tugswarm.record import CoreOut, MavlinkIn, MissionLogReader, TickIn

    rx = ml.MAVLink(None)
    rx.robust_parsing = True
    last = tick = None
    out = []
    for r in MissionLogReader(mission).records():
        if isinstance(r, MavlinkIn):
            if any(m.get_type() == "GLOBAL_POSITION_INT" for m in rx.parse_buffer(r.data) or []):
                last = r.t
        elif isinstance(r, TickIn):
            tick = r.t
        elif isinstance(r, CoreOut) and '"_type":"VelocitySetpoint"' in r.canonical and last is not None:
            out.append(tick - last)
    return np.array(out[-n_last:])


def step_costs(mission: Path, tmp: Path) -> dict[str, np.ndarray]:
    """CPU per pump step [s], by kind, re-running the daemon's own mission log in this process.

    The same pump, codecs and core as the daemon (`tugswarm.loop`), fed the logged inputs, with a
    `MissionRecorder` into a scratch file as its sink (the daemon records too), each step timed with
    ``thread_time``: what the daemon's CPU does per input, without the waits of a loaded machine.
    Kinds: ``position`` (a MAVLink chunk holding GLOBAL_POSITION_INT), ``setpoint tick`` (a tick
    that emitted a setpoint), ``neighbour state`` (a zenoh tug state).
    """
    from tugswarm.config import parse_config
    from tugswarm.loop import build, pump
    from tugswarm.record import MavlinkIn, MissionLogReader, MissionRecorder, TickIn, ZenohIn
    from tugswarm.record.mcaplog import LogHeader

    reader = MissionLogReader(mission)
    header = reader.header
    config = parse_config(dict(header.config), str(mission))
    core, codecs = build(config, header.tug_id)
    inputs = [r for r in reader.records() if isinstance(r, (MavlinkIn, ZenohIn, TickIn))]
    recorder = MissionRecorder(tmp / "step-costs.mcap", LogHeader(tug_id=header.tug_id, config=header.config,
                                                                     seed=header.seed, git_describe="bench"),
                               tmp / "step-costs.tlog")
    costs: dict[str, list[float]] = {"position": [], "setpoint tick": [], "neighbour state": []}
    it = pump(core, codecs, iter(inputs), sink=recorder)
    while True:
        c0 = time.thread_time()
        try:
            step = next(it)
        except StopIteration:
            break
        dt = time.thread_time() - c0
        r = step.input
        if isinstance(r, TickIn):
            if any(type(getattr(o, "command", None)).__name__ == "VelocitySetpoint" for o in step.outputs):
                costs["setpoint tick"].append(dt)
        elif isinstance(r, MavlinkIn):
            if any(type(e).__name__ == "GlobalPosition" for e in step.events):
                costs["position"].append(dt)
        elif "/tug/" in r.key and r.key.endswith("/state"):
            costs["neighbour state"].append(dt)
    recorder.close()
    return {k: np.array(v) for k, v in costs.items()}


# ----------------------------------------------------------------------------- 2. fleet


def machine_seconds() -> tuple[float, float]:
    """(busy, total) CPU seconds of the whole machine so far, all cores (/proc/stat)."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle + iowait
    return (sum(fields) - idle) / CLK_TCK, sum(fields) / CLK_TCK


def bench_fleet(tmp: Path, n: int, seconds: float, sitl_nice: int = 0, law: str = "capture") -> None:
    from tugswarm.config import load_config
    from tugswarm.operator import collect

    cfg_path = write_ring(tmp, n, law)
    cfg = load_config(cfg_path)
    procs: dict[str, subprocess.Popen] = {}

    def spawn(name: str, *args: str, nice: int = 0) -> subprocess.Popen:
        procs[name] = subprocess.Popen([sys.executable, *args], cwd=ROOT, env=ENV, stdout=(tmp / f"{name}.out").open("w"),
                                       stderr=(tmp / f"{name}.err").open("w"), preexec_fn=_niced(nice))
        return procs[name]

    def wait_line(name: str, pattern: str, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if re.search(pattern, (tmp / f"{name}.out").read_text(), flags=re.M):
                return
            if procs[name].poll() is not None:
                raise RuntimeError(f"{name} exited: {(tmp / f'{name}.err').read_text()[-2000:]}")
            time.sleep(0.2)
        raise RuntimeError(f"{name}: no {pattern!r} after {timeout_s} s")

    from tests.integration.fleet_procs import Observer

    obs = None
    try:
        t_launch = time.monotonic()
        spawn("router", "-m", "tugswarm.cli", "router", str(cfg_path))
        wait_line("router", r"^READY", 60)
        spawn("sitl", "-m", "sitl", str(cfg_path), "--zenoh", "--status", "5", nice=sitl_nice)
        wait_line("sitl", r"^\s+connect:", 120)
        spawn("barge", "-m", "tugswarm.cli", "barge", str(cfg_path))
        for tug in cfg.tugs:
            spawn(tug.id, "-m", "tugswarm.cli", "tug", str(cfg_path), "--id", tug.id, "--log-dir", str(tmp / "run"))
        for tug in cfg.tugs:
            wait_line(tug.id, r"^READY", 300)
        t_ready = time.monotonic() - t_launch
        obs = Observer(cfg_path)
        obs.wait(lambda v: all(v.status.get(t.id) is not None and v.status[t.id].phase.name == "WAITING"
                               for t in cfg.tugs), 120, "every tug waiting")
        from tugswarm.core.messages import FleetCommandKind
        from tugswarm.operator import send_command

        # In this process (a `tugswarm fleet start` would add seconds of imports to a saturated machine).
        _cmd, missing = send_command(obs.bus, obs.config, FleetCommandKind.START, wait_s=30.0, issuer="bench",
                                     view=obs.view)
        print(f"START sent{'; no token from ' + ', '.join(missing) if missing else ''}")
        collect(obs.bus, obs.config, 5.0, obs.view)  # let the approach settle in; drain what queued meanwhile
        pids = {name: p.pid for name, p in procs.items()}
        cpu0 = {name: cpu_seconds(pid) for name, pid in pids.items()}
        rq0 = {name: runqueue_seconds(pid) for name, pid in pids.items()}
        m0 = machine_seconds()
        w0 = time.monotonic()
        sim0 = obs.view.truth.t if obs.view.truth is not None else None
        states: dict[str, list[float]] = {t.id: [] for t in cfg.tugs}
        while time.monotonic() - w0 < seconds:
            before = {k: v.seq for k, v in obs.view.state.items()}
            collect(obs.bus, obs.config, 0.5, obs.view)
            for k, v in obs.view.state.items():
                states[k].append(v.seq - before.get(k, v.seq))
        wall = time.monotonic() - w0
        sim1 = obs.view.truth.t if obs.view.truth is not None else None
        sim_speed = (sim1 - sim0) / wall if sim0 is not None and sim1 is not None else math.nan
        cpu = {name: 100 * (cpu_seconds(pid) - cpu0[name]) / wall for name, pid in pids.items()}
        rq = {name: 100 * (runqueue_seconds(pid) - rq0[name]) / wall for name, pid in pids.items()}
        m1 = machine_seconds()
        machine_busy = 100 * (m1[0] - m0[0]) / wall  # of the machine's 100 % x cores
        mem = {name: memory_mb(pid) for name, pid in pids.items()}
        phases = [obs.view.status[t.id].phase.name for t in cfg.tugs if t.id in obs.view.status]
        within = []
        for t in cfg.tugs:
            s = obs.view.state.get(t.id)
            if s is not None:
                within.append(sum(math.hypot(o.x_m - s.x_m, o.y_m - s.y_m) <= cfg.field.ds
                                  for k, o in obs.view.state.items() if k != t.id))
    finally:
        if obs is not None:
            obs.close()
        for name in [t.id for t in cfg.tugs] + ["barge", "sitl", "router"]:
            if name in procs and procs[name].poll() is None:
                procs[name].send_signal(signal.SIGTERM)
        for p in procs.values():
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
    tugs = [t.id for t in cfg.tugs]
    lags = re.findall(r"lag=\s*([\d.]+) s", (tmp / "sitl.out").read_text())
    rates = [sum(states[t]) / wall for t in tugs]
    print(f"\n## {n} daemons (law {law!r}) + SITL + barge bridge + router, star, {wall:.0f} s after the start "
          f"(all READY {t_ready:.0f} s after launch); load average {os.getloadavg()[0]:.1f}")
    print(f"phases: {', '.join(f'{p} x{phases.count(p)}' for p in sorted(set(phases)))}; "
          f"neighbours within ds per tug (median): {np.median(within) if within else 'n/a'} of {n - 1} heard")
    print("(waiting for a CPU: % of the window its threads were ready but not running, summed over threads)")
    print("| process | CPU % of one core | waiting for a CPU % | RSS MB | PSS MB | USS MB |\n"
          "| --- | --- | --- | --- | --- | --- |")
    d_cpu = np.array([cpu[t] for t in tugs])
    for label, names in [(f"tug daemon (median of {n})", tugs), ("SITL", ["sitl"]), ("barge bridge", ["barge"]),
                         ("router", ["router"])]:
        print(f"| {label} | {np.median([cpu[x] for x in names]):.1f} | {np.median([rq[x] for x in names]):.1f} | "
              f"{np.median([mem[x]['rss'] for x in names]):.0f} | "
              f"{np.median([mem[x]['pss'] for x in names]):.0f} | {np.median([mem[x]['uss'] for x in names]):.0f} |")
    total = sum(cpu.values())
    print(f"tug daemons: CPU p10/p90 {pct(d_cpu, 10):.1f}/{pct(d_cpu, 90):.1f} %, sum {d_cpu.sum():.0f} %; all {len(cpu)} "
          f"processes of the fleet {total:.0f} %; the whole machine was busy {machine_busy:.0f} % of its "
          f"{100 * (os.cpu_count() or 1)} % (others' work: {machine_busy - total:.0f} %); SITL niceness {sitl_nice}")
    print(f"own-state rate seen on zenoh per daemon: median {np.median(rates):.2f} Hz (min {min(rates):.2f}, "
          f"configured {cfg.rates.state_hz:g})")
    print(f"SITL over the window: {sim_speed:.3f} sim s per wall s (from its truth messages on zenoh: "
          f"{'real time' if sim_speed >= 0.98 else 'NOT real time'}); lag behind real time since its start, at its "
          f"last status lines: {', '.join(lags[-4:]) or 'n/a'} s")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--latency-s", type=float, default=60.0)
    ap.add_argument("--fleet-s", type=float, default=30.0)
    ap.add_argument("--tugs", type=int, default=20)
    ap.add_argument("--skip-fleet", action="store_true")
    ap.add_argument("--skip-latency", action="store_true")
    ap.add_argument("--profile", action="store_true", help="run the latency daemon under cProfile (DIR/daemon-LAW.prof)")
    ap.add_argument("--smaps", action="store_true", help="print the latency daemon's resident memory by mapping (and keep its smaps: DIR/daemon-LAW.smaps)")
    ap.add_argument("--keep", metavar="DIR", default=None, help="work in DIR and keep the logs")
    ap.add_argument("--laws", default="paper,capture", help="control laws for the latency runs")
    ap.add_argument("--nice", type=int, default=0, help="niceness of the latency run's daemon and baseline (root: < 0)")
    ap.add_argument("--fleet-law", default="capture", help="control law of the fleet run")
    ap.add_argument("--sitl-nice", type=int, default=0, help="niceness of the fleet run's SITL (root: < 0)")
    ap.add_argument("--neighbours", type=int, default=19, help="synthetic neighbours the latency run's daemon hears")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_daemon_") as d:
        tmp = Path(args.keep or d)
        tmp.mkdir(parents=True, exist_ok=True)
        for law in ([] if args.skip_latency else args.laws.split(",")):
            r = bench_latency(tmp, args.latency_s, law, args.nice, args.neighbours, args.profile, args.smaps)
            print(f"## MAVLink position in -> setpoint out, loopback, law {law!r} ({args.latency_s:g} s at 10 Hz, "
                  f"{args.neighbours} neighbours heard at 10 Hz, nice {args.nice}); load average {os.getloadavg()[0]:.1f}")
            print("| path | samples | p50 ms | p90 ms | p99 ms | max ms |\n| --- | --- | --- | --- | --- | --- |")
            print("(tick wait: inside the daemon, newest position received -> its tick; from its mission log)")
            for name in ("baseline (pymavlink echo)", "tug daemon", "tick wait"):
                a = r[name] * 1e3
                print(f"| {name} | {len(a)} | {pct(a, 50):.2f} | {pct(a, 90):.2f} | {pct(a, 99):.2f} | {a.max():.2f} |")
            print("CPU per pump step, the daemon's own log re-run in this process (thread time; recording included):")
            print("| step | samples | p50 ms | p90 ms | p99 ms |\n| --- | --- | --- | --- | --- |")
            for name in ("position", "setpoint tick", "neighbour state"):
                a = r[f"cpu {name}"] * 1e3
                print(f"| {name} | {len(a)} | {pct(a, 50):.3f} | {pct(a, 90):.3f} | {pct(a, 99):.3f} |")
            b, t = r["baseline (pymavlink echo)"], r["tug daemon"]
            mem = r["daemon mem"]
            print(f"ratio daemon / baseline: p50 {pct(t, 50) / pct(b, 50):.1f}x, p99 {pct(t, 99) / pct(b, 99):.1f}x; "
                  f"setpoints {r['daemon setpoint rate Hz'][0]:.2f} Hz; daemon CPU {r['daemon CPU %'][0]:.1f} % of one core; "
                  f"RSS {mem[0]:.0f} MB, PSS {mem[1]:.0f} MB, USS {mem[2]:.0f} MB\n")
        if not args.skip_fleet:
            bench_fleet(tmp, args.tugs, args.fleet_s, args.sitl_nice, args.fleet_law)
    return 0


if __name__ == "__main__":
    sys.exit(main())
