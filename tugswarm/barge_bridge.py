"""``tugswarm barge CONFIG [--log-dir DIR] [--clock monotonic|sim|wall]``: the barge bridge.

The shell around `tugswarm.core.bridge.BridgeCore`: MAVLink from the barge's pose tracker
(``barge.mavlink``, or the SITL's tracker endpoint) in, ``tugswarm/<fleet>/barge/pose`` out. One
loop, as the tug daemon's: drain the link into a `MavlinkSession` (sysid = the tracker's, compid
191; it requests GLOBAL_POSITION_INT, GPS_RAW_INT and ATTITUDE), feed the decoded events to the
core, tick it at ``rates.barge_hz``, put its outputs on zenoh:

- ``tugswarm/<fleet>/barge/pose``: `BargePose` while the input is fresh (stale input: nothing, so
  every tug sees the pose go stale and holds);
- ``tugswarm/<fleet>/barge/status``: the bridge's status (a TugStatus payload with ``tug_id
  "barge"``; its phase reads connecting / waiting / publishing / stale, see
  `tugswarm.core.bridge.BRIDGE_PHASE_NAMES`);
- a liveliness token ``tugswarm/<fleet>/alive/barge/barge``.

With ``--log-dir`` the tracker's MAVLink traffic goes to ``DIR/barge/telemetry.tlog``. SIGINT /
SIGTERM: close everything, exit 0 (the bridge commands nothing). Exit 2: a bad config or address;
exit 3: a transport that cannot be opened; exit 1: the core raised (logged with the input).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy loads OpenBLAS (as tugswarm.daemon)

import zenoh  # noqa: E402

from tugswarm.codec import payloads  # noqa: E402
from tugswarm.codec.mavlink import DROP_KEYS, MavlinkSession  # noqa: E402
from tugswarm.config import ConfigError, FleetConfig, load_config  # noqa: E402
from tugswarm.core.bridge import BRIDGE_ID, BridgeCore  # noqa: E402
from tugswarm.core.commands import LogRecord  # noqa: E402
from tugswarm.core.events import InputDropped, Tick  # noqa: E402
from tugswarm.core.messages import BargePose, TugStatus  # noqa: E402
from tugswarm.daemon import EXIT_CORE, EXIT_OK, EXIT_TRANSPORT, EXIT_USAGE  # noqa: E402
from tugswarm.shell import CLOCKS, StopFlag, make_clock, open_bus, wait_sim_clock, wall_delay  # noqa: E402
from tugswarm.transport.clock import Clock  # noqa: E402
from tugswarm.transport.mavlink_link import MavlinkLink, parse_address  # noqa: E402
from tugswarm.zenoh_plan import plan  # noqa: E402

__all__ = ["main", "BargeBridge", "barge_status_key", "BARGE_STREAMS"]

BARGE_STREAMS = {33: 10.0, 24: 5.0, 30: 10.0}
"""GLOBAL_POSITION_INT, GPS_RAW_INT, ATTITUDE [Hz]: what the bridge asks the tracker for."""


def barge_status_key(fleet: str) -> str:
    """``tugswarm/<fleet>/barge/status``."""
    return payloads.barge_pose_key(fleet).rsplit("/", 1)[0] + "/status"


def _say(text: str) -> None:
    print(f"barge bridge: {text}", file=sys.stderr, flush=True)


class BargeBridge:
    """The barge bridge's shell. `run` returns the exit status."""

    def __init__(self, config: FleetConfig, *, log_dir: Path | None = None, clock: str = "monotonic",
                 clock_wait_s: float = 30.0) -> None:
        self.config = config
        self.plan = plan(config, "barge")
        self.log_dir, self.clock_kind, self.clock_wait_s = log_dir, clock, clock_wait_s
        self.stop = StopFlag()
        fleet = config.fleet.name
        self.pose_key, self.status_key = payloads.barge_pose_key(fleet), barge_status_key(fleet)
        self.session = MavlinkSession(vehicle_sysid=config.barge.sysid, streams=BARGE_STREAMS,
                                      link_timeout_s=config.timeouts.link_s)
        self.core = BridgeCore(config)
        self._drops = 0
        self.bus: Any = None
        self.link: MavlinkLink | None = None
        self.tlog: Any = None

    def run(self) -> int:
        self.stop.install()
        clock = make_clock(self.clock_kind)
        try:
            try:
                self._open(clock)
            except (zenoh.ZError, OSError, RuntimeError) as err:
                _say(f"cannot start: {err}")
                return EXIT_TRANSPORT
            print(f"READY barge mavlink={self.config.barge_mavlink} {self.plan.describe()} clock={self.clock_kind}",
                  flush=True)
            return self._loop(clock)
        finally:
            for closer in (self.tlog, self.link, self.bus):
                if closer is not None:
                    try:
                        closer.close()
                    except Exception as err:  # keep closing the others
                        _say(f"closing {type(closer).__name__}: {err}")

    def _open(self, clock: Clock) -> None:
        fleet = self.config.fleet.name
        self.bus = bus = open_bus(self.plan, self.stop, clock=clock)
        if not wait_sim_clock(clock, bus, fleet, self.stop, self.clock_wait_s):
            raise RuntimeError(f"no sim clock on {payloads.clock_key(fleet)} within {self.clock_wait_s:g} s")
        bus.declare_publisher(self.pose_key, "barge-pose")
        bus.declare_publisher(self.status_key, "tug-status")
        bus.declare_token(payloads.alive_key(fleet, "barge", BRIDGE_ID))
        self.link = MavlinkLink(self.config.barge_mavlink, clock)
        if self.log_dir is not None:
            from tugswarm.record.tlog import TlogWriter

            path = Path(self.log_dir) / "barge" / "telemetry.tlog"
            path.parent.mkdir(parents=True, exist_ok=True)
            self.tlog = TlogWriter(path, epoch_offset_s=time.time() - clock.now())

    def _loop(self, clock: Clock) -> int:
        assert self.link is not None
        period = 1.0 / self.config.rates.barge_hz
        next_tick = clock.now()
        event: Any = None
        try:
            while not self.stop:
                for t, data in self.link.recv():
                    if self.tlog is not None:
                        self.tlog.write_rx(t, data)
                    for event in self._decode(t, data):
                        self.core.handle(event)
                now = clock.now()
                if now >= next_tick:
                    next_tick = max(next_tick + period, now)
                    for frame in self.session.on_tick(now):
                        self._send(now, frame)
                    event = Tick(t=now)
                    for out in self.core.handle(event):
                        self._publish(out)
                    continue
                self.link.wait(min(wall_delay(clock, next_tick - now), 0.2))
        except Exception as exc:  # a bug (house rule 8)
            _say(f"core raised {type(exc).__name__}: {exc}\n  on input: {event!r}\n{traceback.format_exc()}")
            return EXIT_CORE
        return EXIT_OK

    def _decode(self, t: float, data: bytes) -> list[Any]:
        events: list[Any] = list(self.session.receive(data, t))
        counters = self.session.counters
        drops = sum(counters[k] for k in DROP_KEYS) + counters["rejected"] + counters["internal_error"]
        events += [InputDropped(t=t, channel="mavlink", reason="frame")] * (drops - self._drops)
        self._drops = drops
        return events

    def _send(self, t: float, frame: bytes) -> None:
        assert self.link is not None
        self.link.send(frame)
        if self.tlog is not None:
            self.tlog.write_tx(t, frame)

    def _publish(self, out: Any) -> None:
        if isinstance(out, BargePose):
            self.bus.put(self.pose_key, payloads.encode(out), "barge-pose")
        elif isinstance(out, TugStatus):
            self.bus.put(self.status_key, payloads.encode(out), "tug-status")
        elif isinstance(out, LogRecord):
            _say(f"t={out.t:.2f} {out.kind}: {out.text}")


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry (see the module doc)."""
    from tugswarm.cli import help_description
    parser = argparse.ArgumentParser(prog="tugswarm barge", description=help_description(__doc__))
    parser.add_argument("config", help="fleet config (TOML)")
    parser.add_argument("--log-dir", default=None, help="run directory (DIR/barge/telemetry.tlog)")
    parser.add_argument("--clock", choices=CLOCKS, default="monotonic", help="as tugswarm tug --clock")
    parser.add_argument("--clock-wait", type=float, default=30.0, help="seconds to wait for the first sim clock message")
    args = parser.parse_args(argv)
    try:
        config = load_config(args.config)
        parse_address(config.barge_mavlink)
    except ConfigError as err:
        print(f"tugswarm barge: {err}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as err:
        print(f"tugswarm barge: {args.config}: barge.mavlink: {err}", file=sys.stderr)
        return EXIT_USAGE
    return BargeBridge(config, log_dir=Path(args.log_dir) if args.log_dir else None, clock=args.clock,
                       clock_wait_s=args.clock_wait).run()


if __name__ == "__main__":
    sys.exit(main())
