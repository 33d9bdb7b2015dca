"""The SITL as a launch runs it: ``python -m tugswarm.fleet.sitl_node CONFIG --run-dir D [--speed X]``.

``python -m sitl CONFIG --zenoh`` (`sitl.sim.Sim`, `sitl.server.Server`, `sitl.fleet_bus.FleetBus`)
plus the run directory's ground truth, which only the process holding the world can write:

- the fleet's **sim clock** on zenoh (``tugswarm/<fleet>/clock``, `SimClock`) at about 20 Hz of wall
  time (at least 10 per sim second), which daemons started with ``--clock sim`` follow;
- its **ground truth** summary (``tugswarm/<fleet>/sitl/truth``, `SitlTruth`) at `TRUTH_PUBLISH_HZ`
  of sim time, for the launcher's live status and its grasp check (both through `FleetBus`, whose
  session is the ``sitl`` role of `tugswarm.zenoh_plan`);
- the run directory's **ground truth files** (`tugswarm.fleet.truth`): ``RUN_DIR/sitl/truth.csv``
  at 10 Hz, and on exit ``incidents.json`` and ``final.json`` (each autopilot's last mode).

`truth_message` builds the same `SitlTruth` for the lock-step engine (no zenoh there).
SIGINT / SIGTERM end it; the files are finished on every exit path. Exit status 0, or 2 on a configuration or port error.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from typing import Any

from tugswarm.config import ConfigError, load_config
from tugswarm.core.messages import SitlTruth, TruthTug
from tugswarm.fleet.truth import TruthRecorder

__all__ = ["main", "truth_message", "TRUTH_PUBLISH_HZ", "CLOCK_WALL_HZ"]

TRUTH_PUBLISH_HZ = 2.0
"""`SitlTruth` messages per second of sim time."""
CLOCK_WALL_HZ = 20.0
"""`SimClock` messages per wall second (at least 10 per sim second)."""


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tugswarm.fleet.sitl_node", description=__doc__.splitlines()[0])
    parser.add_argument("config", help="fleet TOML (the run directory's resolved config)")
    parser.add_argument("--run-dir", required=True, help="where sitl/truth.csv, incidents.json and final.json go")
    parser.add_argument("--speed", type=float, default=1.0, help="sim seconds per wall second (> 0)")
    parser.add_argument("--seed", type=int, default=None, help="override fleet.seed")
    parser.add_argument("--status", type=float, default=0.0, metavar="S", help="print sim time every S sim seconds")
    args = parser.parse_args(argv)
    if not args.speed > 0:
        parser.error("--speed: must be > 0 (the fleet follows this clock)")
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
        server = Server(sim, endpoints, speed=args.speed, clock_hz=1.0 / sim.world.dt)
    except OSError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    server.install_signal_handlers()
    recorder = TruthRecorder(args.run_dir, names[:-1], sim.world.dt)
    bus = None
    try:
        from sitl.fleet_bus import FleetBus

        try:
            bus = FleetBus(cfg, sim, truth_hz=TRUTH_PUBLISH_HZ)
        except Exception as err:  # zenoh.ZError: a port in use, or no router to connect to
            print(f"error: zenoh: {err}", file=sys.stderr)
            return 2
        hook = _Hook(sim, bus, recorder, args.speed)
        server.on_clock = hook
        server.print_banner()
        hook(sim.t, args.speed)  # time zero on the bus, and the first truth row, at once
        server.run(status_every_s=args.status)
    finally:
        recorder.finish(sim.world, sim.autopilots[:-1])
        print(f"stopped at sim t={sim.t:.2f} s\n{server.counters_report()}", flush=True)
        server.close()
        if bus is not None:
            bus.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
