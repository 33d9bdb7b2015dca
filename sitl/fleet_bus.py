"""The SITL on the fleet's zenoh: the sim clock and the ground truth (``python -m sitl CONFIG --zenoh``).

IMPURE (a zenoh session). Publishes, on the fleet's key space (docs/architecture.md):

- ``tugswarm/<fleet>/clock``: `SimClock` (sim time, speed factor) at the server's clock rate, so
  daemons started with ``--clock sim`` run on the simulator's time (the server calls `on_clock`);
- ``tugswarm/<fleet>/sitl/truth``: `SitlTruth` (barge and tug poses, attached flags, incident count)
  at ``truth_hz`` of sim time, for live status and end-to-end tests;
- a liveliness token ``tugswarm/<fleet>/alive/sitl/sitl``.

With ``gate`` (a `tugswarm.fleet.pacing.ProgressGate`) it also listens to the fleet's progress: every
tug's state and status and the barge bridge's pose and status carry the sim time of the tick that
made them, and `may_step` (the server's gate) says whether the world may step past the slowest of
them by no more than the gate's lag; a liveliness token that goes away stops the wait for its owner.
With the gate's sync points on, `on_positions` (the server's hook before it sends positions) freezes
the clock at that instant (`SimClock` with speed 0) and sets a sync point per tug that gets one, so
each daemon ticks on its position at exactly the position's sim time (`tugswarm.fleet.pacing`). The
clock never announces a time before one it announced (a follower would refuse it).

The session follows the fleet's topology (`tugswarm.zenoh_plan`, role ``sitl``): multicast scouting
off, explicit endpoints. `incident_record` is the full incident list for a file at exit.
"""

from __future__ import annotations

import math
from typing import Any

from tugswarm.codec import payloads
from tugswarm.codec.errors import DecodeError
from tugswarm.core.messages import FleetCommandKind, Phase, SimClock, SitlTruth, TruthTug
from tugswarm.fleet.pacing import sync_time
from tugswarm.transport.zenoh_bus import ZenohBus
from tugswarm.zenoh_plan import plan

__all__ = ["FleetBus", "incident_record"]


class FleetBus:
    """Publishes the sim clock and the ground truth of ``sim`` (a `sitl.sim.Sim`).

    Raises:
        zenoh.ZError: the session cannot be opened (a port in use, no router in a star).
    """

    def __init__(self, config: Any, sim: Any, *, truth_hz: float = 5.0, retry_s: float = 10.0,
                 gate: Any = None, wall: Any = None, start_hold: Any = None) -> None:
        p = plan(config, "sitl")
        self.sim = sim
        self.ids = [t.id for t in config.tugs]
        self.fleet = config.fleet.name
        self.bus = ZenohBus.open(p.mode, p.listen, p.connect, p.lease_ms, retry_s=retry_s)
        self.plan = p
        self._clock_key = payloads.clock_key(self.fleet)
        self._truth_key = payloads.truth_key(self.fleet)
        self.bus.declare_publisher(self._clock_key, "sim-clock")
        self.bus.declare_publisher(self._truth_key, "sitl-truth")
        self.bus.declare_token(payloads.alive_key(self.fleet, "sitl", "sitl"))
        self._truth_period = 1.0 / truth_hz
        self._next_truth = -math.inf
        self._seq = {"clock": 0, "truth": 0}
        self._clock_floor = -math.inf  # the latest time announced: the clock never goes back
        self.gate = gate
        self.start_hold = start_hold
        """A `tugswarm.fleet.pacing.StartHold` (with the gate): the world waits for START at its instant."""
        self._wall = wall
        self._progress_kinds: dict[str, tuple[str, str, bool]] = {}  # key -> (kind, source, joins)
        if gate is not None:
            import time

            self._wall = wall or time.monotonic
            from tugswarm.barge_bridge import barge_status_key

            fleet = self.fleet
            for tug_id in self.ids:
                self._progress_kinds[payloads.tug_state_key(fleet, tug_id)] = ("tug-state", f"tug/{tug_id}", True)
                self._progress_kinds[payloads.tug_status_key(fleet, tug_id)] = ("tug-status", f"tug/{tug_id}", False)
            self._progress_kinds[payloads.barge_pose_key(fleet)] = ("barge-pose", "barge", True)
            self._progress_kinds[barge_status_key(fleet)] = ("tug-status", "barge", False)
            self.bus.subscribe(payloads.tug_key_pattern(fleet, "*"), capacity=max(256, 64 * len(self.ids)))
            self.bus.subscribe(payloads.barge_pose_key(fleet), capacity=256)
            self.bus.subscribe(barge_status_key(fleet), capacity=64)
            self.bus.watch(payloads.alive_pattern(fleet, "*"))
            self._cmd_key = payloads.cmd_key(fleet)
            self.bus.subscribe(self._cmd_key, capacity=64)
            self.bad_progress = 0
            """Progress samples that did not decode."""

    def may_step(self, sim_t: float) -> bool:
        """The server's gate: take the fleet's progress, then may the world step from ``sim_t``?"""
        gate, wall_t = self.gate, self._wall()
        hold = self.start_hold
        for s in self.bus.poll():
            if s.key == self._cmd_key:
                if hold is not None:
                    try:
                        cmd = payloads.decode("fleet-cmd", s.payload)
                    except DecodeError:
                        continue
                    if cmd.kind == FleetCommandKind.START:
                        hold.started(wall_t)
                continue
            known = self._progress_kinds.get(s.key)
            if known is None:
                continue
            try:
                msg = payloads.decode(known[0], s.payload)
            except DecodeError:
                self.bad_progress += 1
                continue
            gate.progress(known[1], float(msg.t), wall_t, join=known[2])
            if hold is not None and known[0] == "tug-status" and known[1].startswith("tug/"):
                hold.status(known[1][4:], msg.phase == Phase.WAITING)
        for p in self.bus.poll_presence():
            parsed = payloads.parse_alive_key(p.key)
            if parsed is not None and not p.alive:
                role, node = parsed[1], parsed[2]
                gate.gone(f"tug/{node}" if role == "tug" else role)
        ok = gate.may_step(sim_t, wall_t)
        return (hold is None or hold.may_step(sim_t, wall_t)) and ok

    def on_positions(self, sim_t: float, indices: list[int]) -> bool:
        """The server's sync hook: vehicles ``indices`` are about to get a position at ``sim_t``.

        Sets a sync point for each tug among them that the gate waits for, and if there is one,
        freezes the followers' clock at ``sim_t`` (before the positions leave). Returns True then.
        """
        gate = self.gate
        if gate is None or gate.sync_timeout_s <= 0:
            return False
        wall_t = self._wall()
        t_sync = sync_time(sim_t)  # a hair later: see its doc
        synced = [gate.sync(f"tug/{self.ids[i]}", t_sync, wall_t) for i in indices if i < len(self.ids)]
        if not any(synced):
            return False
        self.on_clock(t_sync, 0.0, truth=False)
        return True

    def on_clock(self, sim_t: float, speed: float, *, truth: bool = True) -> None:
        """The server's clock hook: publish the clock, and the truth when due."""
        sim_t = max(sim_t, self._clock_floor)
        self._clock_floor = sim_t
        self._seq["clock"] += 1
        self.bus.put(self._clock_key, payloads.encode(SimClock(seq=self._seq["clock"], sim_time_s=sim_t,
                                                               speed_factor=speed)))
        if truth and sim_t >= self._next_truth:
            self._next_truth = sim_t + self._truth_period
            self.bus.put(self._truth_key, payloads.encode(self.truth()))

    def truth(self) -> SitlTruth:
        """The world's ground truth now."""
        world = self.sim.world
        ts, b = world.tug_state(), world.barge_state()
        self._seq["truth"] += 1
        tugs = tuple(
            TruthTug(tug_id=tug_id, x_m=float(ts.position_m[i, 0]), y_m=float(ts.position_m[i, 1]),
                     yaw_rad=float(ts.yaw_rad[i]), vx_mps=float(ts.velocity_world_mps[i, 0]),
                     vy_mps=float(ts.velocity_world_mps[i, 1]), attached=bool(ts.attached[i]))
            for i, tug_id in enumerate(self.ids)
        )
        return SitlTruth(seq=self._seq["truth"], t=float(world.t), barge_x_m=float(b.position_m[0]),
                         barge_y_m=float(b.position_m[1]), barge_yaw_rad=float(b.yaw_rad),
                         barge_vx_mps=float(b.velocity_world_mps[0]), barge_vy_mps=float(b.velocity_world_mps[1]),
                         barge_yaw_rate_radps=float(b.body_velocity[2]), incidents=len(world.incidents), tugs=tugs)

    def close(self) -> None:
        """Close the session (idempotent)."""
        self.bus.close()


def incident_record(sim: Any, tug_ids: list[str]) -> dict[str, Any]:
    """The run's outcome from the simulator's own record (JSON-ready): incidents, attachment, time."""
    world = sim.world
    return {
        "t": float(world.t),
        "attached": {tug_id: bool(a) for tug_id, a in zip(tug_ids, world.attached, strict=True)},
        "incidents": [{"t": float(i.t), "kind": i.kind, "who": [tug_ids[k] for k in i.who], "severity": float(i.severity)}
                      for i in world.incidents],
    }
