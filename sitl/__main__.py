"""``python -m sitl CONFIG [--speed X] [--seed S]`` (also ``tugswarm sitl CONFIG``).

Reads the fleet config (origin, hull, tugs with start poses and system ids, ports), builds the world
and one emulated ArduPilot Rover per tug plus the barge tracker, prints the endpoints and serves them
until SIGINT / SIGTERM. Exit status: 0 on a clean stop, 2 on a configuration or port error.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from sitl.server import Endpoint, Server
from sitl.sim import Sim, SimOptions
from tugswarm.config import ConfigError, load_config

__all__ = ["main"]


def _parse_param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r}: write NAME=VALUE, e.g. WP_SPEED=0.4")
    try:
        return name.strip().upper(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: {value!r} is not a number") from None


def main(argv: list[str] | None = None) -> int:
    from tugswarm.cli import help_description
    parser = argparse.ArgumentParser(prog="python -m sitl", description=help_description(__doc__))
    parser.add_argument("config", help="fleet TOML (e.g. configs/demo.toml)")
    parser.add_argument("--speed", type=float, default=1.0, help="sim seconds per wall second; 0 = unpaced")
    parser.add_argument("--seed", type=int, default=None, help="override fleet.seed (noise, current)")
    parser.add_argument("--duration", type=float, default=None, help="stop after this much sim time [s]")
    parser.add_argument("--param", type=_parse_param, action="append", default=[], metavar="NAME=VALUE",
                        help="ArduPilot parameter for every tug autopilot (repeatable)")
    parser.add_argument("--status", type=float, default=0.0, metavar="S", help="print sim time every S sim seconds")
    parser.add_argument("--zenoh", action="store_true",
                        help="publish the sim clock and ground truth on the fleet's zenoh (sitl/fleet_bus.py)")
    parser.add_argument("--truth-out", metavar="FILE", default=None,
                        help="write the incident record (JSON: incidents, attached, t) here at exit")
    args = parser.parse_args(argv)
    if args.speed < 0:
        parser.error("--speed: must be >= 0")
    try:
        cfg = load_config(args.config)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    options = SimOptions(client_timeout_s=cfg.sitl.client_timeout_s, unix_epoch_s=time.time(),
                         param_overrides=tuple(args.param))
    try:
        sim = Sim.from_config(cfg, seed=args.seed, options=options)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except ValueError as err:  # a --param name the emulated Rover does not have
        print(f"error: --param {err}", file=sys.stderr)
        return 2
    names = [t.id for t in cfg.tugs] + ["barge-tracker"]
    sysids = [t.sysid for t in cfg.tugs] + [cfg.barge.sysid]
    endpoints = [Endpoint(i, names[i], sysids[i], cfg.sitl.host, cfg.sitl.port(i)) for i in range(len(names))]
    try:
        server = Server(sim, endpoints, speed=args.speed)
    except OSError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    bus = None
    if args.zenoh:
        from sitl.fleet_bus import FleetBus

        try:
            bus = FleetBus(cfg, sim)
        except Exception as err:  # zenoh.ZError: a port in use, or no router to connect to
            print(f"error: zenoh: {err}", file=sys.stderr)
            server.close()
            return 2
        server.on_clock = bus.on_clock
    server.install_signal_handlers()
    server.print_banner()
    try:
        server.run(duration_s=args.duration, status_every_s=args.status)
    finally:
        print(f"stopped at sim t={sim.t:.2f} s\n{server.counters_report()}", flush=True)
        server.close()
        if bus is not None:
            bus.close()
        if args.truth_out:
            import json

            from sitl.fleet_bus import incident_record

            Path(args.truth_out).write_text(json.dumps(incident_record(sim, [t.id for t in cfg.tugs]), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
