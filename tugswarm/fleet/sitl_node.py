"""The SITL as a launch runs it: ``python -m tugswarm.fleet.sitl_node CONFIG --run-dir D [--speed X]``.

``python -m sitl CONFIG --zenoh`` (`sitl.sim.Sim`, `sitl.server.Server`, `sitl.fleet_bus.FleetBus`)
plus the run directory's ground truth, which only the process holding the world can write:

- the fleet's **sim clock** on zenoh (``tugswarm/<fleet>/clock``, `SimClock`) at about 20 Hz of wall
  time (at least 10 per sim second), which daemons started with ``--clock sim`` follow;
- its **ground truth** summary (``tugswarm/<fleet>/sitl/truth``, `SitlTruth`) at `TRUTH_PUBLISH_HZ`
  of sim time, for the launcher's live status and its grasp check (both through `FleetBus`, whose
  session is the ``sitl`` role of `tugswarm.zenoh_plan`);
- the run directory's **ground truth files** (`tugswarm.fleet.truth`): ``RUN_DIR/sitl/truth.csv``
  at 10 Hz, and on exit ``incidents.json`` and ``final.json`` (each autopilot's last mode);
- **conservative time sync** (`tugswarm.fleet.pacing.ProgressGate`, ``--max-lag``): the world does
  not step more than ``--max-lag`` sim seconds past the slowest daemon's last published tick (tug
  states and statuses, the bridge's pose and status), so ``--speed X`` is an upper bound and a late
  daemon holds the sim instead of falling behind it; ``RUN_DIR/sitl/pacing.json`` says how often and
  how long it held, and for whom. ``--max-lag 0`` turns it off (free-running pacing).
- **sync points** (``--sync-timeout``, on by default with the time sync): when a tug is sent its own
  position the clock is frozen at that instant and the world waits until the tug's daemon has ticked
  on it, so the position -> setpoint loop has the same sim-time delay at every ``--speed``
  (`tugswarm.fleet.pacing`); ``pacing.json`` also holds the measured loop delays per tug
  (`sitl.loop_delay.LoopDelays`: the daemon's tick stamp, the setpoint's arrival and the autopilot
  loop that applies it, each relative to the position, in sim ms). With them the world also waits at
  t = 0 until every endpoint has a client (every daemon and the bridge connected): start-up costs no
  sim time; and once every tug is WAITING, the world stands at the launcher's START instant
  (`tugswarm.fleet.pacing.StartHold`) until the START has reached every daemon. ``--sync-timeout 0``
  turns all three off.

`truth_message` builds the same `SitlTruth` for the lock-step engine (no zenoh there).
SIGINT / SIGTERM end it; the files are finished on every exit path. Exit status 0, or 2 on a configuration or port error.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tugswarm.config import ConfigError, load_config
from tugswarm.core.messages import SitlTruth, TruthTug
from tugswarm.fleet.truth import TruthRecorder

__all__ = ["main", "truth_message", "TRUTH_PUBLISH_HZ", "CLOCK_WALL_HZ", "MAX_LAG_S", "MAX_DEBT_S", "DROP_AFTER_S",
           "SYNC_TIMEOUT_S", "SYNC_HEAD_START_S"]

TRUTH_PUBLISH_HZ = 2.0
"""`SitlTruth` messages per second of sim time."""
CLOCK_WALL_HZ = 20.0
"""`SimClock` messages per wall second (at least 10 per sim second)."""
MAX_LAG_S = 0.3
"""Default ``--max-lag``: sim seconds the world may run past the slowest daemon (10 Hz states + delivery)."""
MAX_DEBT_S = 0.1
"""Wall seconds of schedule a late SITL may make up by running unpaced (``--speed`` stays an upper bound)."""
DROP_AFTER_S = 1.0
"""Default ``--drop-after``: wall seconds of silence after which a daemon is no longer waited for."""
SYNC_TIMEOUT_S = 0.25
"""Default ``--sync-timeout``: wall seconds a sync point is waited for (a daemon answers in milliseconds)."""
SYNC_HEAD_START_S = 0.003
"""Wall seconds between freezing the clock and sending the positions (zenoh delivers the clock first)."""


def truth_message(world: Any, tug_ids: Sequence[str], seq: int) -> SitlTruth:
    """The world's `SitlTruth` now (also used by the lock-step engine)."""
    ts, b = world.tug_state(), world.barge_state()
    tugs = tuple(
        TruthTug(tug_id=tug_id, x_m=float(ts.position_m[i, 0]), y_m=float(ts.position_m[i, 1]),
                 yaw_rad=float(ts.yaw_rad[i]), vx_mps=float(ts.velocity_world_mps[i, 0]),
                 vy_mps=float(ts.velocity_world_mps[i, 1]), attached=bool(ts.attached[i]))
        for i, tug_id in enumerate(tug_ids))
    return SitlTruth(seq=seq % 2**32, t=float(world.t), barge_x_m=float(b.position_m[0]), barge_y_m=float(b.position_m[1]),
                     barge_yaw_rad=float(b.yaw_rad), barge_vx_mps=float(b.velocity_world_mps[0]),
                     barge_vy_mps=float(b.velocity_world_mps[1]), barge_yaw_rate_radps=float(b.body_velocity[2]),
                     incidents=len(world.incidents) % 2**32, tugs=tugs)


class _Hook:
    """The server's per-step hook: a truth row when due; the zenoh clock and truth (`FleetBus`) at ~20 Hz wall."""

    def __init__(self, sim: Any, bus: Any, recorder: TruthRecorder, speed: float) -> None:
        self.sim, self.bus, self.recorder = sim, bus, recorder
        dt = sim.world.dt
        # at least 10 clock messages per sim second, about CLOCK_WALL_HZ per wall second
        self.clock_every = min(max(1, round(speed / (CLOCK_WALL_HZ * dt))), max(1, round(0.1 / dt)))
        self._next_clock = 0

    def __call__(self, sim_t: float, speed: float) -> None:
        k = self.sim.world.step_count
        if self.recorder.due(k):
            self.recorder.sample(self.sim.world)
        if k >= self._next_clock:
            self._next_clock = k - k % self.clock_every + self.clock_every
            self.bus.on_clock(sim_t, speed)


def _write_json(path: Path, record: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=1) + "\n")


def _pacing_record(bus: Any, server: Any, args: Any, start: tuple[float, float] | None,
                   names: Sequence[str] = ()) -> dict[str, Any]:
    """What the pacing did: the speed achieved, and the conservative sync's waits (JSON-ready)."""
    wall_s = time.monotonic() - start[0] if start else 0.0
    sim_s = server.sim.t - start[1] if start else 0.0
    gate = getattr(bus, "gate", None) if bus is not None else None
    stats = gate.stats(time.monotonic()) if gate is not None else None
    return {"speed": args.speed, "max_lag_s": args.max_lag if gate is not None else None,
            "drop_after_s": args.drop_after if gate is not None else None, "wall_s": round(wall_s, 3),
            "sim_s": round(sim_s, 3), "sim_per_wall": round(sim_s / wall_s, 4) if wall_s > 0 else 0.0,
            "stalls": stats.stalls if stats else 0, "held_wall_s": round(server.paused_wall_s, 3),
            "dropped": stats.dropped if stats else 0, "stalls_by_source": stats.by_source if stats else {},
            "sync_timeout_s": args.sync_timeout if gate is not None and gate.sync_timeout_s > 0 else None,
            "syncs": stats.syncs if stats else 0, "syncs_exact": stats.syncs_exact if stats else 0,
            "sync_timeouts": stats.sync_timeouts if stats else 0,
            "sync_wall_s": round(stats.sync_wall_s, 3) if stats else 0.0,
            "start_hold": bus.start_hold.outcome if bus is not None and bus.start_hold is not None else None,
            "loop_delay": server.loop_delays.summary(dict(enumerate(names))) if server.loop_delays else {}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tugswarm.fleet.sitl_node", description=__doc__.splitlines()[0])
    parser.add_argument("config", help="fleet TOML (the run directory's resolved config)")
    parser.add_argument("--run-dir", required=True, help="where sitl/truth.csv, incidents.json and final.json go")
    parser.add_argument("--speed", type=float, default=1.0, help="sim seconds per wall second (> 0)")
    parser.add_argument("--seed", type=int, default=None, help="override fleet.seed")
    parser.add_argument("--status", type=float, default=0.0, metavar="S", help="print sim time every S sim seconds")
    parser.add_argument("--max-lag", type=float, default=MAX_LAG_S, metavar="S",
                        help=f"sim seconds the world may run past the slowest daemon (default {MAX_LAG_S:g}; 0 = off)")
    parser.add_argument("--drop-after", type=float, default=DROP_AFTER_S, metavar="S",
                        help=f"stop waiting for a daemon silent this many wall seconds (default {DROP_AFTER_S:g})")
    parser.add_argument("--sync-timeout", type=float, default=SYNC_TIMEOUT_S, metavar="S",
                        help="freeze the clock at each tug's position until its daemon ticked on it, at most S wall "
                             f"seconds (default {SYNC_TIMEOUT_S:g}; 0 = off; needs --max-lag > 0)")
    args = parser.parse_args(argv)
    if not args.speed > 0:
        parser.error("--speed: must be > 0 (the fleet follows this clock)")
    if args.max_lag < 0 or not args.drop_after > 0 or args.sync_timeout < 0:
        parser.error("--max-lag, --sync-timeout: must be >= 0; --drop-after: must be > 0")
    from sitl.loop_delay import LoopDelays
    from sitl.server import Endpoint, Server
    from sitl.sim import Sim, SimOptions

    try:
        cfg = load_config(args.config)
        sim = Sim.from_config(cfg, seed=args.seed, options=SimOptions(client_timeout_s=cfg.sitl.client_timeout_s,
                                                                      unix_epoch_s=time.time()))
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    names = [t.id for t in cfg.tugs] + ["barge-tracker"]
    sysids = [t.sysid for t in cfg.tugs] + [cfg.barge.sysid]
    endpoints = [Endpoint(i, names[i], sysids[i], cfg.sitl.host, cfg.sitl.port(i)) for i in range(len(names))]
    try:
        server = Server(sim, endpoints, speed=args.speed, clock_hz=1.0 / sim.world.dt, max_debt_s=MAX_DEBT_S,
                        sync_head_start_s=SYNC_HEAD_START_S, loop_delays=LoopDelays())
    except OSError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    server.install_signal_handlers()
    recorder = TruthRecorder(args.run_dir, names[:-1], sim.world.dt)
    bus, wall0 = None, None
    try:
        from sitl.fleet_bus import FleetBus
        from tugswarm.fleet.pacing import ProgressGate, StartHold

        gate = hold = None
        if args.max_lag > 0:
            gate = ProgressGate(max_lag_s=args.max_lag, drop_after_s=args.drop_after,
                                sync_timeout_s=args.sync_timeout)
            if args.sync_timeout > 0:
                hold = StartHold([t.id for t in cfg.tugs])
        try:
            bus = FleetBus(cfg, sim, truth_hz=TRUTH_PUBLISH_HZ, gate=gate, start_hold=hold)
        except Exception as err:  # zenoh.ZError: a port in use, or no router to connect to
            print(f"error: zenoh: {err}", file=sys.stderr)
            return 2
        hook = _Hook(sim, bus, recorder, args.speed)
        server.on_clock = hook
        if gate is not None:
            server.gate, server.on_pause = bus.may_step, bus.on_clock
            if args.sync_timeout > 0:
                server.on_positions = bus.on_positions
                server.hold_for_clients = True  # start-up costs no sim time: every run starts alike
        server.print_banner()
        wall0 = (time.monotonic(), sim.t)
        hook(sim.t, args.speed)  # time zero on the bus, and the first truth row, at once
        server.run(status_every_s=args.status)
    finally:
        recorder.finish(sim.world, sim.autopilots[:-1])
        pacing = _pacing_record(bus, server, args, wall0, names)
        _write_json(Path(args.run_dir) / "sitl" / "pacing.json", pacing)
        print(f"stopped at sim t={sim.t:.2f} s ({pacing['sim_per_wall']:.2f} sim s per wall s; held "
              f"{pacing['held_wall_s']:.1f} s in {pacing['stalls']} waits for late daemons and "
              f"{pacing['syncs']} sync points, {pacing['sync_timeouts']} timed out)\n{server.counters_report()}",
              flush=True)
        server.close()
        if bus is not None:
            bus.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
