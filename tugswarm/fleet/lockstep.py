"""Lock-step mode: the SITL world and every tug's core in ONE process, on sim time, as fast as the CPU allows.

What is the same as a live launch: the config, the SITL (`sitl.sim.Sim`: world, emulated Rover
autopilots, vehicles speaking MAVLink bytes), each tug's `TugCore` and `TugCodecs` driven through
`tugswarm.loop.pump` with a `MissionRecorder` as sink (so the run directory holds the same mission
logs and ``tugswarm replay`` works on it), the pure barge bridge (`BridgeCore` behind its own
`MavlinkSession`), the launcher's `FleetMonitor` and fleet commands (START once every tug reports
WAITING, HOLD on every exit path). What differs is only the transport: MAVLink bytes and zenoh
payloads travel through an in-memory queue with a modelled latency and loss instead of UDP and
zenoh, and time is the world's step counter instead of a clock.

The transport model (`LinkModel`, `LockstepOptions`): every delivery is an entry ``(due time, seq,
destination, record)`` in one heap; ``seq`` is a global counter, so ties resolve in send order.
Autopilot links (tug and tracker) use ``options.mavlink``; zenoh between processes uses
``options.zenoh``; the tugs' states to each other additionally pass the config's ``[radio]``
(latency added, loss drawn per receiver). Loss draws come from one numpy Generator seeded from
``fleet.seed`` (and a fixed stream tag, so they do not share the world's noise stream).

Determinism: the outputs are a function of the config, the options and the seed. Nothing reads a
clock except the optional status callback's wall clock (``wall``), which only decides when a line
is printed. Two runs with one seed write identical summaries, truth files and mission-log records.

One physics step of the loop (``world.dt``): deliver due bytes to the vehicles -> ``sim.step`` ->
ground-truth row when due -> poll the vehicles after an autopilot loop -> per node (tugs in config
order, then the bridge) its due records, then its tick when due -> route every output.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from tugswarm.codec import payloads
from tugswarm.codec.mavlink import DROP_KEYS, MavlinkSession
from tugswarm.config import config_to_table
from tugswarm.core import vehicle as vh
from tugswarm.core.bridge import BridgeCore
from tugswarm.core.events import InputDropped, Tick
from tugswarm.core.messages import BargePose, FleetCommand, FleetCommandKind, Phase, TugStatus
from tugswarm.core.modes import Phase as CorePhase
from tugswarm.fleet.sitl_node import TRUTH_PUBLISH_HZ, truth_message
from tugswarm.fleet.status import ISSUER, FleetMonitor
from tugswarm.fleet.truth import TruthRecorder
from tugswarm.loop import build, pump
from tugswarm.record.records import CoreOut, MavlinkIn, MavlinkOut, TickIn, ZenohIn, ZenohOut

__all__ = ["LinkModel", "LockstepOptions", "Outcome", "Lockstep", "ISSUER"]


def _scheduler(config: Any) -> Any:
    """The daemon's tick scheduler, built as `tugswarm.daemon.TugDaemon` builds it."""
    from tugswarm.shell import TickScheduler

    period = 1.0 / config.rates.control_hz
    return TickScheduler(period, fallback_s=2.5 * period)


@dataclass(frozen=True, slots=True)
class LinkModel:
    """A one-way in-memory link."""

    latency_s: float = 0.0
    """Added delay [s]; 0 = delivered at the next node turn (same step) or the next physics step (vehicles)."""
    loss: float = 0.0
    """Probability that one message is lost, in [0, 1)."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.latency_s <= 5.0:
            raise ValueError(f"latency_s: must be in [0, 5] s, got {self.latency_s!r}")
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"loss: must be in [0, 1), got {self.loss!r}")


@dataclass(frozen=True, slots=True)
class LockstepOptions:
    """How the in-memory transports behave and what the run writes (the config gives everything else)."""

    mavlink: LinkModel = field(default_factory=lambda: LinkModel(latency_s=0.002))
    """Autopilot links (a serial/UDP link of a few ms)."""
    zenoh: LinkModel = field(default_factory=lambda: LinkModel(latency_s=0.001))
    """Zenoh between processes on one machine (about 1 ms, reference §4); ``[radio]`` adds to tug states."""
    timeout_s: float | None = None
    """End without grasp at this sim time [s]; None = ``run.timeout_s``."""
    hold_s: float = 2.0
    """Sim time run after the final HOLD command, so it reaches every autopilot [s]."""
    record: bool = True
    """Write mission logs (``tugs/<id>/mission.mcap`` + ``telemetry.tlog``)."""
    epoch_offset_s: float = 0.0
    """UNIX time of sim time 0, for the logs' headers (0 keeps the logs independent of the wall clock)."""
    git_describe: str = ""


@dataclass(frozen=True, slots=True)
class Outcome:
    """How a lock-step run ended."""

    reason: Literal["grasp", "timeout", "interrupted"]
    start_t_s: float | None
    """Sim time of the START command (None if the fleet never got ready)."""
    end_t_s: float
    """Sim time when the end condition was met (before the final HOLD period)."""
    final_t_s: float
    steps: int


Dest = tuple[str, int]  # ("vehicle", i) | ("tug", i) | ("bridge", 0) | ("monitor", 0)


class _Bridge:
    """The barge bridge's pure core with its MAVLink session, wired as `tugswarm.barge_bridge` wires them."""

    def __init__(self, config: Any) -> None:
        from tugswarm.barge_bridge import BARGE_STREAMS, barge_status_key

        self.core = BridgeCore(config)
        self.session = MavlinkSession(vehicle_sysid=config.barge.sysid, streams=BARGE_STREAMS,
                                      link_timeout_s=config.timeouts.link_s)
        fleet = config.fleet.name
        self.pose_key = payloads.barge_pose_key(fleet)
        self.status_key = barge_status_key(fleet)
        self._drops = 0

    def feed(self, record: Any) -> tuple[list[bytes], list[ZenohOut]]:
        t = record.t
        if isinstance(record, TickIn):
            frames = self.session.on_tick(t)
            events: list[Any] = [Tick(t=t)]
        else:
            frames, events = [], list(self.session.receive(record.data, t))
            counters = self.session.counters  # the shell's drop accounting (BargeBridge._decode)
            drops = sum(counters[k] for k in DROP_KEYS) + counters["rejected"] + counters["internal_error"]
            events += [InputDropped(t=t, channel="mavlink", reason="frame")] * (drops - self._drops)
            self._drops = drops
        outs = []
        for event in events:
            for msg in self.core.handle(event):
                if isinstance(msg, BargePose):
                    outs.append(ZenohOut(t, self.pose_key, payloads.encode(msg)))
                elif isinstance(msg, TugStatus):
                    outs.append(ZenohOut(t, self.status_key, payloads.encode(msg)))
        return frames, outs


class Lockstep:
    """The lock-step fleet (see the module doc).

    Args:
        config: the resolved fleet config.
        run_dir: the run directory (created by the caller).
        options: transport model, timeout, recording.
    """

    def __init__(self, config: Any, run_dir: str | Path, options: LockstepOptions | None = None) -> None:
        from sitl.sim import Sim
        from tugswarm.record.mcaplog import LogHeader
        from tugswarm.record.recorder import MissionRecorder

        self.config = config
        self.options = opts = options or LockstepOptions()
        self.run_dir = Path(run_dir)
        self.sim = Sim.from_config(config)
        self.dt = self.sim.world.dt
        self.ids = [t.id for t in config.tugs]
        self.n = len(self.ids)
        self.fleet = config.fleet.name
        self.rng = np.random.default_rng([config.fleet.seed, 0x7E57])
        self.nodes = [build(config, i) for i in self.ids]
        self.recorders: list[Any] = [None] * self.n
        if opts.record:
            table = config_to_table(config)
            for k, tug_id in enumerate(self.ids):
                header = LogHeader(tug_id=tug_id, config=table, seed=config.fleet.seed, git_describe=opts.git_describe,
                                   epoch_offset_s=opts.epoch_offset_s, extra={"mode": "lockstep"})
                self.recorders[k] = MissionRecorder.in_run_dir(self.run_dir, header)
        self.bridge = _Bridge(config)
        self.monitor = FleetMonitor(config)
        self.truth = TruthRecorder(self.run_dir, self.ids, self.dt)
        self.truth.sample(self.sim.world)  # t = 0
        self.schedulers = [_scheduler(config) for _ in self.ids]
        self.bridge_every = max(1, round(1.0 / (config.rates.barge_hz * self.dt)))
        self.truth_every = max(1, round(1.0 / (TRUTH_PUBLISH_HZ * self.dt)))
        self._to_vehicles: list[tuple[float, int, Dest, Any]] = []
        self._to_nodes: list[tuple[float, int, Dest, Any]] = []
        self._seq = 0
        self._cmd_seq = 0
        self._truth_seq = 0
        self.lost = 0
        self._state_keys = {payloads.tug_state_key(self.fleet, i): k for k, i in enumerate(self.ids)}
        self._status_prefix = f"tugswarm/{self.fleet}/tug/"
        self._fleet_keys = {payloads.barge_pose_key(self.fleet), payloads.cmd_key(self.fleet)}
        self._announce_presence()

    # ------------------------------------------------------------------ transport
    @property
    def t(self) -> float:
        return round(self.sim.t, 9)

    def _send(self, due: float, dest: Dest, record: Any) -> None:
        self._seq += 1
        heap = self._to_vehicles if dest[0] == "vehicle" else self._to_nodes
        heapq.heappush(heap, (round(due, 9), self._seq, dest, record))

    @staticmethod
    def _pop(heap: list[tuple[float, int, Dest, Any]], t: float) -> dict[Dest, list[Any]]:
        out: dict[Dest, list[Any]] = {}
        limit = t + 1e-9
        while heap and heap[0][0] <= limit:
            _, _, dest, record = heapq.heappop(heap)
            out.setdefault(dest, []).append(record)
        return out

    def _lost(self, loss: float) -> bool:
        if loss and self.rng.random() < loss:
            self.lost += 1
            return True
        return False

    def _announce_presence(self) -> None:
        """Each tug sees the others' liveliness tokens at start (a zenoh session's history)."""
        for k in range(self.n):
            for other in self.ids:
                if other != self.ids[k]:
                    self._send(0.0, ("tug", k), ZenohIn(0.0, payloads.alive_key(self.fleet, "tug", other), b"", "put"))

    def _route_zenoh(self, out: ZenohOut) -> None:
        """Deliver one zenoh put to its subscribers (tugs: states, barge pose, commands; monitor: all)."""
        t, z, key = out.t, self.options.zenoh, out.key
        self._send(t + z.latency_s, ("monitor", 0), out)
        publisher = self._state_keys.get(key)
        if publisher is not None:  # a tug state: every other tug, through the radio
            radio = self.config.radio
            for k in range(self.n):
                if k != publisher and not self._lost(max(radio.loss, z.loss)):
                    self._send(t + z.latency_s + radio.latency_s, ("tug", k), ZenohIn(t + z.latency_s + radio.latency_s, key, out.data))
        elif key in self._fleet_keys:
            for k in range(self.n):
                if not self._lost(z.loss):
                    self._send(t + z.latency_s, ("tug", k), ZenohIn(t + z.latency_s, key, out.data))

    def command(self, kind: FleetCommandKind) -> None:
        """Publish a fleet command as the launcher does."""
        self._cmd_seq += 1
        msg = FleetCommand(kind=kind, seq=self._cmd_seq, t=self.t, issuer=ISSUER)
        self._route_zenoh(ZenohOut(self.t, payloads.cmd_key(self.fleet), payloads.encode(msg)))

    # ------------------------------------------------------------------ one step
    def _tug(self, k: int, records: list[Any], t: float) -> None:
        """Feed one tug its due records, then its tick if the daemon's scheduler says so (as its loop does)."""
        core, codecs = self.nodes[k]
        sched = self.schedulers[k]
        mav = self.options.mavlink
        for step in pump(core, codecs, self._with_tick(records, sched, t), sink=self.recorders[k]):
            setpoint = False
            for out in step.outputs:
                if isinstance(out, MavlinkOut):
                    if not self._lost(mav.loss):
                        self._send(out.t + mav.latency_s, ("vehicle", k), out.data)
                elif isinstance(out, ZenohOut):
                    self._route_zenoh(out)
                elif isinstance(out, CoreOut) and isinstance(out.command, vh.VelocitySetpoint):
                    setpoint = True
            if isinstance(step.input, TickIn):  # TugDaemon._observe
                sched.observed(step.input.t, core.phase is CorePhase.APPROACH, setpoint)
            elif any(isinstance(event, vh.GlobalPosition) for event in step.events):
                sched.position(step.input.t)

    @staticmethod
    def _with_tick(records: list[Any], sched: Any, t: float) -> Any:
        yield from records
        if t >= sched.next_tick():  # checked after the records, which may have moved it
            sched.ticked(t)
            yield TickIn(t)

    def step(self) -> None:
        """One physics step of the whole fleet.

        Whatever a node sends during a step is delivered at the earliest on the next one (so a zero
        latency means "one physics step"), except the vehicles' telemetry, which is produced by the
        world step itself and reaches the nodes in the same step when the link latency is zero.
        """
        sim, mav = self.sim, self.options.mavlink
        for (_, i), chunks in self._pop(self._to_vehicles, self.t).items():
            for data in chunks:
                sim.receive(i, data, ("daemon", i))
        loop_step = sim.is_loop_step
        sim.step()
        t, k = self.t, sim.world.step_count
        if self.truth.due(k):
            self.truth.sample(sim.world)
        if loop_step:
            for i in range(self.n + 1):
                dest: Dest = ("tug", i) if i < self.n else ("bridge", 0)
                for _client, data in sim.poll(i):
                    if not self._lost(mav.loss):
                        self._send(t + mav.latency_s, dest, MavlinkIn(t + mav.latency_s, data))
        if k % self.truth_every == 0:
            self._truth_seq += 1
            self.monitor.on_message(truth_message(sim.world, self.ids, self._truth_seq), t)
        due = self._pop(self._to_nodes, t)
        for i in range(self.n):
            self._tug(i, due.get(("tug", i), []), t)
        bridge_records = due.get(("bridge", 0), [])
        if k % self.bridge_every == 0:
            bridge_records.append(TickIn(t))
        for record in bridge_records:
            frames, outs = self.bridge.feed(record)
            for data in frames:
                if not self._lost(mav.loss):
                    self._send(t + mav.latency_s, ("vehicle", self.n), data)
            for out in outs:
                self._route_zenoh(out)
        for record in due.get(("monitor", 0), ()):
            self._monitor(record)

    def _monitor(self, out: ZenohOut) -> None:
        key = out.key
        if (key.startswith(self._status_prefix) and key.endswith("/status")) or key == self.bridge.status_key:
            kind = "tug-status"
        elif key in self._state_keys:
            kind = "tug-state"
        else:
            return
        self.monitor.on_message(payloads.decode(kind, out.data), self.t)

    # ------------------------------------------------------------------ the run
    def run(self, *, stop: Callable[[], bool] = lambda: False, on_status: Callable[[FleetMonitor, float], None] | None = None,
            wall: Callable[[], float] | None = None, status_every_s: float = 1.0) -> Outcome:
        """Run to grasp, timeout or ``stop()``; HOLD; finish the files.

        Args:
            stop: polled every step; True ends the run as interrupted (a signal handler's flag).
            on_status: called with the monitor and the sim time about every ``status_every_s`` of
                ``wall`` time (or of sim time when ``wall`` is None).
        """
        timeout = self.options.timeout_s if self.options.timeout_s is not None else self.config.run.timeout_s
        start_t: float | None = None
        reason: Literal["grasp", "timeout", "interrupted"] = "timeout"
        clock = wall or (lambda: self.t)
        next_status = clock()
        try:
            while True:
                self.step()
                t = self.t
                if start_t is None and self.monitor.all_in(Phase.WAITING):
                    self.command(FleetCommandKind.START)
                    start_t = t
                if start_t is not None and self.monitor.grasped():
                    reason = "grasp"
                    break
                if t >= timeout - 1e-9:
                    break
                if stop():
                    reason = "interrupted"
                    break
                if on_status is not None and clock() >= next_status:
                    on_status(self.monitor, t)
                    next_status = clock() + status_every_s
            end_t = self.t
            self.command(FleetCommandKind.HOLD)
            for _ in range(max(1, round(self.options.hold_s / self.dt))):
                self.step()
            if on_status is not None:
                on_status(self.monitor, self.t)
        finally:
            self.close()
        return Outcome(reason, start_t, end_t, self.t, self.sim.world.step_count)

    def close(self) -> None:
        """Finish the truth files and the mission logs (idempotent)."""
        self.truth.finish(self.sim.world, self.sim.autopilots[: self.n])
        for rec in self.recorders:
            if rec is not None:
                rec.close()
