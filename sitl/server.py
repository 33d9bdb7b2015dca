"""The SITL's impure shell: one UDP endpoint per vehicle on loopback, real-time pacing, clean shutdown.

Every vehicle (tug i = index i in config order, the barge tracker = index N) gets a UDP socket bound to
``sitl.host : sitl.base_port + sitl.port_stride * index``. Like mavlink-router or pymavlink's
``udpin``, an endpoint answers every client that has sent it a valid MAVLink packet in the last
``sitl.client_timeout_s``: a daemon (``udpout:127.0.0.1:PORT``), MAVProxy (``--master
udpout:127.0.0.1:PORT``) and QGroundControl (a UDP link to that host and port) can share a tug.

The loop: drain every socket (non-blocking), one physics step, send what the vehicles produced (after
each autopilot loop), then wait for the wall clock. ``speed`` is sim seconds per wall second; 0 runs as
fast as the CPU allows. Sim time never depends on the wall clock: a slow machine runs slower than
real time (reported as ``lag`` in the status line), it does not skip physics. A server that fell
behind its schedule catches up unpaced; with ``max_debt_s`` by at most that much wall time (a fleet's
SITL: a burst of unpaced steps would starve the processes that follow its clock, and ``speed``
stays an upper bound); the rest is dropped from the schedule.

An optional ``gate(sim_t) -> bool`` (a fleet's conservative time sync, `sitl.fleet_bus.FleetBus.
may_step`) can hold the world before a step: the sockets are still drained, ``on_pause(sim_t, 0)``
announces the pause (and is repeated every ``pause_repeat_s`` of wall time), ``on_pause(sim_t,
speed)`` the resumption, and the wall schedule restarts from the resumption (no catch-up burst);
a pause shorter than ``max_debt_s`` is made up like any other delay instead (so the short waits of a
sync point cost no speed when the server has slack, as at real time).

Sync points (``on_positions``, a fleet's deterministic loop delay, `sitl.fleet_bus.FleetBus.
on_positions`): after an autopilot loop, before the datagrams go out, ``on_positions(sim_t, indices)``
is told which vehicles are about to receive a ``GLOBAL_POSITION_INT``; if it returns True (it froze
the followers' clock and set sync points on the gate) the server waits ``sync_head_start_s`` of wall
time before sending, so the frozen clock reaches the daemons before their positions do.
With ``hold_for_clients`` the world does not step until every endpoint has heard a client (a fleet:
every daemon and the bridge connected), announced as a pause; so a fleet's start-up costs no sim
time, whatever X and however long its processes take to start.
``loop_delays`` (a `sitl.loop_delay.LoopDelays`) records the position -> setpoint delays in sim time.

SIGINT and SIGTERM stop the loop; sockets are closed and per-vehicle counters printed.
"""

from __future__ import annotations

import math
import selectors
import signal
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

from sitl.loop_delay import GLOBAL_POSITION_INT, LoopDelays, frame_ids
from sitl.sim import Sim

__all__ = ["Server", "Endpoint"]


@dataclass(frozen=True, slots=True)
class Endpoint:
    index: int
    name: str
    sysid: int
    host: str
    port: int


class Server:
    """Serve a :class:`~sitl.sim.Sim` over UDP.

    Args:
        sim: the simulation (vehicle order = endpoint order).
        endpoints: one per vehicle, same order.
        speed: sim seconds per wall second (1 = real time, 0 = unpaced).
        on_clock: called as ``on_clock(sim_t, speed)`` at ``clock_hz`` of sim time (a sim-clock
            publisher can hang here).
        out: where the banner and the status go.

    Raises:
        OSError: a port cannot be bound (the message names it).
    """

    def __init__(self, sim: Sim, endpoints: list[Endpoint], speed: float = 1.0,
                 on_clock: Callable[[float, float], None] | None = None, clock_hz: float = 10.0,
                 out: TextIO = sys.stdout, gate: Callable[[float], bool] | None = None,
                 on_pause: Callable[[float, float], None] | None = None, max_debt_s: float = math.inf,
                 pause_repeat_s: float = 0.25,
                 on_positions: Callable[[float, list[int]], bool] | None = None,
                 sync_head_start_s: float = 0.001, loop_delays: LoopDelays | None = None,
                 hold_for_clients: bool = False) -> None:
        if len(endpoints) != len(sim.vehicles):
            raise ValueError(f"endpoints: need {len(sim.vehicles)}, got {len(endpoints)}")
        if speed < 0:
            raise ValueError(f"speed: must be >= 0, got {speed}")
        self.sim = sim
        self.endpoints = endpoints
        self.speed = speed
        self.on_clock = on_clock
        self.clock_period_s = 1.0 / clock_hz
        self.out = out
        self.gate, self.on_pause = gate, on_pause
        self.max_debt_s, self.pause_repeat_s = max_debt_s, pause_repeat_s
        self.on_positions, self.sync_head_start_s, self.loop_delays = on_positions, sync_head_start_s, loop_delays
        self.hold_for_clients = hold_for_clients
        self._heard: set[int] = set()
        self.paused_wall_s = 0.0
        """Wall time spent held by the gate [s]."""
        self.stopping = False
        self.socks: list[socket.socket] = []
        self._selector = selectors.DefaultSelector()
        try:
            for ep in endpoints:
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                try:
                    sock.bind((ep.host, ep.port))
                except OSError as err:
                    sock.close()
                    raise OSError(err.errno, f"{ep.name}: cannot bind UDP {ep.host}:{ep.port}: {err.strerror}") from None
                sock.setblocking(False)
                self.socks.append(sock)
                self._selector.register(sock, selectors.EVENT_READ, ep.index)
        except OSError:
            self.close()
            raise

    def print_banner(self) -> None:
        pace = "unpaced" if self.speed == 0 else f"{self.speed:g}x real time"
        print(f"tugswarm SITL: {len(self.endpoints) - 1} tugs + barge tracker, {pace}, "
              f"physics {1.0 / self.sim.world.dt:g} Hz", file=self.out)
        for ep in self.endpoints:
            print(f"  {ep.name:<16} sysid {ep.sysid:<3} udp {ep.host}:{ep.port}", file=self.out)
        first = self.endpoints[0]
        print(f"  connect: mavproxy.py --master udpout:{first.host}:{first.port}  "
              f"(QGroundControl: a UDP link to {first.host}:{first.port})", file=self.out, flush=True)

    def install_signal_handlers(self) -> None:
        def stop(signum: int, frame: object) -> None:
            del signum, frame
            self.stopping = True
        signal.signal(signal.SIGINT, stop)
        signal.signal(signal.SIGTERM, stop)

    def _drain(self) -> None:
        sim = self.sim
        # one epoll/select call per step instead of a failing recvfrom per socket (matters at 50+ tugs)
        for key, _events in self._selector.select(0):
            i, sock = key.data, key.fileobj
            while True:
                try:
                    data, addr = sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # e.g. ICMP port unreachable from a vanished client (Linux reports it)
                    break
                sim.receive(i, data, addr)
                self._heard.add(i)
                if self.loop_delays is not None:
                    self.loop_delays.received(i, sim.t, sim.next_loop_t, data)

    def _send(self) -> None:
        sim = self.sim
        batches = [sim.poll(i) for i in range(len(self.socks))]
        if self.on_positions is not None or self.loop_delays is not None:
            # which vehicles get a position now (a daemon ticks on it): the sync points of this step
            positions = [i for i, batch in enumerate(batches)
                         if any(msg_id == GLOBAL_POSITION_INT for _, data in batch for msg_id, _ in frame_ids(data))]
            if self.loop_delays is not None:
                self.loop_delays.positions_sent(positions, sim.t)
            if (positions and self.on_positions is not None and self.on_positions(sim.t, positions)
                    and self.sync_head_start_s > 0):
                time.sleep(self.sync_head_start_s)
        for sock, batch in zip(self.socks, batches, strict=True):
            for addr, data in batch:
                try:
                    sock.sendto(data, addr)
                except OSError:
                    pass  # a client that went away; it expires after client_timeout_s

    def run(self, duration_s: float | None = None, status_every_s: float = 0.0) -> None:
        """Run until stopped (or for ``duration_s`` of sim time)."""
        sim = self.sim
        wall0 = wall_start = time.monotonic()
        sim0 = sim_start = sim.t
        next_clock = sim.t
        next_status = sim.t + status_every_s if status_every_s > 0 else float("inf")
        pause_since: float | None = None
        next_announce = 0.0
        while not self.stopping and (duration_s is None or sim.t - sim_start < duration_s - 1e-9):
            self._drain()
            waiting = self.hold_for_clients and len(self._heard) < len(self.socks)
            if waiting or (self.gate is not None and not self.gate(sim.t)):
                now = time.monotonic()
                if pause_since is None:
                    pause_since, next_announce = now, now
                if self.on_pause is not None and now >= next_announce:
                    self.on_pause(sim.t, 0.0)
                    next_announce = now + self.pause_repeat_s
                self._selector.select(0.001)  # a packet or 1 ms, then ask again
                continue
            if pause_since is not None:
                now = time.monotonic()
                self.paused_wall_s += now - pause_since
                if now - pause_since > self.max_debt_s:
                    wall0, sim0 = now, sim.t  # the schedule restarts here
                pause_since = None
                if self.on_pause is not None:
                    self.on_pause(sim.t, self.speed)
            loop_step = sim.is_loop_step
            sim.step()
            if loop_step:
                self._send()
            if self.on_clock is not None and sim.t >= next_clock:
                self.on_clock(sim.t, self.speed)
                next_clock += self.clock_period_s
            if sim.t >= next_status:
                elapsed = time.monotonic() - wall_start
                lag = elapsed - (sim.t - sim_start) / self.speed if self.speed else 0.0
                print(f"t={sim.t:8.1f} s  lag={max(lag, 0.0):6.2f} s  held {self.paused_wall_s:6.2f} s  "
                      f"speed {(sim.t - sim_start) / max(elapsed, 1e-9):5.2f}x", file=self.out, flush=True)
                next_status += status_every_s
            if self.speed > 0:
                # packets that arrive meanwhile wait in the socket buffer for the next step's drain
                # (at most one physics step of latency, less than Rover's 20 ms loop)
                wait = wall0 + (sim.t - sim0) / self.speed - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                elif wait < -self.max_debt_s:
                    wall0 -= wait + self.max_debt_s  # forget the debt beyond max_debt_s

    def counters_report(self) -> str:
        lines = []
        for ep, vehicle in zip(self.endpoints, self.sim.vehicles, strict=True):
            c = vehicle.counters
            lines.append(f"  {ep.name:<16} rx {c.rx_packets} pkts (bad crc {c.rx_bad_crc}, malformed {c.rx_malformed}, "
                         f"unknown {c.rx_unknown_msgid}, other target {c.rx_other_target}, unhandled "
                         f"{c.rx_unhandled}), {c.commands} commands, tx {c.tx_packets} pkts")
        return "\n".join(lines)

    def close(self) -> None:
        for sock in self.socks:
            self._selector.unregister(sock)
            sock.close()
        self.socks = []
        self._selector.close()
