"""``tugswarm tug CONFIG --id ID [--log-dir DIR] [--clock monotonic|sim|wall]``: one tug's daemon.

The imperative shell around the pure tug core. One thread, one loop:

1. drain the autopilot link (`MavlinkLink`, the config's address; the session identifies as the
   tug's onboard controller, sysid = the tug's, compid 191, and requests its streams) and the zenoh
   subscriptions (neighbour states through the emulated radio of ``[radio]``, the barge pose, fleet
   commands, liveliness of the other tugs), every record stamped with the daemon's clock;
2. feed them, and ticks, through `tugswarm.loop.pump` (the same pump replay runs) with the mission
   recorder as its sink, so everything received and sent is in ``LOG_DIR/tugs/<id>/``;
3. put what each step produced on the wire (MAVLink frames to the autopilot, zenoh puts);
4. sleep until the next input or the next tick (`TickScheduler`).

Exit paths (for a supervisor, ``tugswarm launch``):

- SIGINT / SIGTERM: command HOLD (the core has no shutdown input, so the shell encodes a zero-speed
  setpoint and ``SetMode(HOLD)`` with a MAVLink session of its own, resends until the heartbeat
  shows HOLD, at most 3 s), flush the logs, close every session, exit **0**. HOLD is *not* commanded
  when a human has taken the vehicle (OVERRIDDEN), or when the daemon never commanded a vehicle that
  is not in GUIDED. The HOLD frames go to the ``.tlog`` and the mission log's ``shell/mavlink/tx``
  channel (`MissionRecorder.shell_tx`: logged, not compared by replay).
- An exception from the core: logged with the input that caused it (stderr and the mission log),
  no more setpoints, exit **1**: restart me. If the last heartbeat shows the vehicle in GUIDED and this
  daemon commanded it, HOLD is sent blind (three times; the broken core is not asked to read the reply);
  otherwise the vehicle is left alone (the autopilot's 3 s guided timeout stops a GUIDED boat anyway).
- While HOLD is being resent on SIGINT / SIGTERM, a heartbeat showing any other mode than HOLD or the
  mode at shutdown (a human switched it) stops the resending: the daemon never fights the operator.
- A bad config or address: the message names the file and the key, exit **2** before any socket.
- A transport that cannot be opened (zenoh, the link, no sim clock): exit **3**.

Stdout carries one line, ``READY tug <id> ...``, once the sessions are open; stderr carries the
core's log lines (transitions, overrides, faults).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import socket
import sys
import time
import traceback
from collections.abc import Iterator, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

# One BLAS thread, set before numpy (imported below by the config and later the core) loads OpenBLAS: the core's
# matrices are at most 6x6, and on a 2-core machine running 20 daemons a BLAS thread pool per process only adds
# threads and contention (docs/daemon.md, "Performance"). An explicit setting in the environment wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import zenoh  # noqa: E402

from tugswarm.codec import payloads  # noqa: E402
from tugswarm.config import ConfigError, FleetConfig, config_to_table, load_config  # noqa: E402
from tugswarm.core import vehicle as vh  # noqa: E402
from tugswarm.core.modes import Phase  # noqa: E402
from tugswarm.record.records import CoreOut, Inbound, LogOut, MavlinkIn, MavlinkOut, TickIn, ZenohIn, ZenohOut, describe  # noqa: E402
from tugswarm.shell import CLOCKS, StopFlag, TickScheduler, make_clock, open_bus, wait_sim_clock, wall_delay  # noqa: E402
from tugswarm.transport.clock import Clock  # noqa: E402
from tugswarm.transport.mavlink_link import MavlinkLink, parse_address  # noqa: E402
from tugswarm.transport.zenoh_bus import RadioModel, ZenohBus  # noqa: E402
from tugswarm.zenoh_plan import plan_tug  # noqa: E402

__all__ = ["main", "TugDaemon", "TickScheduler", "EXIT_OK", "EXIT_CORE", "EXIT_USAGE", "EXIT_TRANSPORT"]

EXIT_OK, EXIT_CORE, EXIT_USAGE, EXIT_TRANSPORT = 0, 1, 2, 3
_HOLD_CONFIRM_S = 3.0
_HOLD_RESEND_S = 0.5
_HOLD = vh.SetMode(mode=int(vh.RoverMode.HOLD))


def _say(who: str, text: str) -> None:
    print(f"{who}: {text}", file=sys.stderr, flush=True)


class SendFirst:
    """The mission recorder as the pump's sink, its writes held until the loop is idle.

    The pump records each inbound record before the core sees it and its outputs after, before
    yielding the step; writing them costs about as much as the core's own work (MCAP records, the
    tlog), and a setpoint waited for all of it. Here the calls are queued in order and written when
    the loop is about to sleep (`flush`), after the step's frames are on the wire, so the log holds
    the same records in the same order. A core exception writes the queue first, then the error,
    so the input that caused it is still in the log; at most ``limit`` calls are held.
    """

    def __init__(self, recorder: Any, limit: int = 256) -> None:
        self.recorder, self.limit = recorder, limit
        self._held: list[tuple[bool, Any]] = []  # (is an input, record or step), in call order

    def input(self, record: Inbound) -> None:
        self._held.append((True, record))

    def outputs(self, step: Any) -> None:
        self._held.append((False, step))
        if len(self._held) >= self.limit:
            self.flush()

    def error(self, record: Inbound, exc: BaseException) -> None:
        self.flush()
        self.recorder.error(record, exc)

    def flush(self) -> None:
        held, self._held = self._held, []
        for is_input, item in held:
            if is_input:
                self.recorder.input(item)
            else:
                self.recorder.outputs(item)


class TugDaemon:
    """One tug's shell (see the module doc). `run` returns the exit status."""

    def __init__(self, config: FleetConfig, tug_id: str, *, log_dir: Path, clock: str = "monotonic",
                 restart: int | None = None, clock_wait_s: float = 30.0) -> None:
        self.config, self.tug_id = config, tug_id
        self.tug = config.tug(tug_id)
        self.index = config.tug_index(tug_id)
        self.plan = plan_tug(config, tug_id)
        self.log_dir, self.clock_kind, self.restart, self.clock_wait_s = log_dir, clock, restart, clock_wait_s
        self.stop = StopFlag()
        self.who = f"tug {tug_id}"
        fleet = config.fleet.name
        self._kinds = {payloads.tug_state_key(fleet, tug_id): "tug-state",
                       payloads.tug_status_key(fleet, tug_id): "tug-status"}
        self._commanded = False
        self._last: Inbound | None = None
        self.bus: ZenohBus | None = None
        self.link: MavlinkLink | None = None
        self.recorder: Any = None
        self.sink: SendFirst | None = None

    # ------------------------------------------------------------ setup
    def _radio(self) -> RadioModel | None:
        r = self.config.radio
        if r.loss == 0.0 and r.latency_s == 0.0:
            return None
        return RadioModel(loss=r.loss, latency_s=r.latency_s, seed=self.config.fleet.seed + self.index)

    def _open(self, clock: Clock) -> None:
        fleet = self.config.fleet.name
        self.bus = bus = open_bus(self.plan, self.stop, clock=clock, radio=self._radio())
        if not wait_sim_clock(clock, bus, fleet, self.stop, self.clock_wait_s):
            raise RuntimeError(f"no sim clock on {payloads.clock_key(fleet)} within {self.clock_wait_s:g} s")
        for key, kind in self._kinds.items():
            bus.declare_publisher(key, kind)
        bus.subscribe(payloads.tug_key_pattern(fleet, "state"), radio=True)
        bus.subscribe(payloads.barge_pose_key(fleet), capacity=64)
        bus.subscribe(payloads.cmd_key(fleet), capacity=64)
        bus.watch(payloads.alive_pattern(fleet, "tug"))
        bus.declare_token(payloads.alive_key(fleet, "tug", self.tug_id))
        self.link = MavlinkLink(self.tug.mavlink or "", clock)

    def _recorder(self, clock: Clock) -> Any:
        from tugswarm.record.mcaplog import LogHeader
        from tugswarm.record.recorder import MissionRecorder, git_describe, tug_log_paths

        log_dir = self.log_dir
        if log_dir.name == self.tug_id and log_dir.parent.name == "tugs":  # given RUN_DIR/tugs/<id> itself
            log_dir = log_dir.parent.parent
        restart = self.restart
        if restart is None:  # the first free mission-<n> (a supervisor's restart keeps the earlier logs)
            restart = 0
            while any(p.exists() for p in tug_log_paths(log_dir, self.tug_id, restart)):
                restart += 1
        header = LogHeader(
            tug_id=self.tug_id, config=config_to_table(self.config), seed=self.config.fleet.seed,
            git_describe=git_describe(), epoch_offset_s=time.time() - clock.now(),
            extra={"host": socket.gethostname(), "pid": str(os.getpid()), "clock": self.clock_kind,
                   "restart": str(restart), "zenoh": self.plan.describe(), "mavlink": self.tug.mavlink or ""},
        )
        return MissionRecorder.in_run_dir(log_dir, header, restart)

    # ------------------------------------------------------------ run
    def run(self) -> int:
        """Open, loop until a signal or a core error, shut down. Returns the exit status."""
        self.stop.install()
        clock = make_clock(self.clock_kind)
        try:
            try:
                self._open(clock)
                self.recorder = self._recorder(clock)
            except (zenoh.ZError, OSError, RuntimeError) as err:
                _say(self.who, f"cannot start: {err}")
                return EXIT_TRANSPORT
            if self.stop:
                return EXIT_OK
            from tugswarm.loop import build

            core, codecs = build(self.config, self.tug_id)
            print(f"READY tug {self.tug_id} mavlink={self.tug.mavlink} {self.plan.describe()} clock={self.clock_kind}",
                  flush=True)
            status = self._loop(core, codecs, clock)
            if status == EXIT_OK:
                self._shutdown(core, codecs, clock)
            return status
        finally:
            self._close()

    def _loop(self, core: Any, codecs: Any, clock: Clock) -> int:
        from tugswarm.loop import pump

        period = 1.0 / self.config.rates.control_hz
        sched = TickScheduler(period, fallback_s=2.5 * period)
        self.scheduler = sched
        self.sink = sink = SendFirst(self.recorder)
        try:
            try:
                for step in pump(core, codecs, self._inbound(clock, sched), sink=sink):
                    self._send(step.to_send)
                    self._observe(step, core, sched)
            finally:
                sink.flush()
        except Exception as exc:  # a bug in the core or a codec (house rule 8): stop commanding
            what = describe(self._last) if self._last is not None else "(no input)"
            _say(self.who, f"core raised {type(exc).__name__}: {exc}\n  on input: {what}\n{traceback.format_exc()}"
                           f"  no more setpoints: {self._hold_after_core_error(codecs, clock)}")
            return EXIT_CORE
        return EXIT_OK

    def _hold_after_core_error(self, codecs: Any, clock: Clock) -> str:
        """HOLD, sent blind, when the core is broken but the vehicle is still ours in GUIDED; what was done.

        The core cannot be asked anything (its phase may be what broke), so the shell decides from the last
        heartbeat it decoded: a vehicle in GUIDED that this daemon commanded is ours to stop; any other mode
        is a human's (or was never ours) and is left alone. Nothing is read back: reading goes through the
        core. HOLD is safer than waiting for the 3 s guided timeout, which lets the boat coast meanwhile.
        """
        hb = codecs.mavlink.last_heartbeat
        if not self._commanded or hb is None or hb.mode != vh.RoverMode.GUIDED:
            mode = "no heartbeat" if hb is None else hb.mode_name
            return f"not commanding HOLD ({mode}, commanded by us: {self._commanded}); the autopilot's guided timeout applies"
        session = self._shell_session()
        try:
            for _ in range(3):  # UDP may lose one; the autopilot takes a repeated SetMode as a no-op
                self._send_logged(clock.now(), session.encode(_HOLD))
        except OSError as err:
            return f"HOLD could not be sent ({err}); the autopilot's guided timeout applies"
        return "commanded HOLD (sent 3 times, not confirmed: the core is not trusted to read the reply)"

    def _inbound(self, clock: Clock, sched: TickScheduler) -> Iterator[Inbound]:
        assert self.bus is not None and self.link is not None
        bus, link = self.bus, self.link
        while not self.stop:
            for t, data in link.recv():
                yield self._remember(MavlinkIn(t, data))
            # A fresh own position ticks *before* the neighbours' samples are drained: those cost about
            # 0.13 ms each (19 neighbours at 10 Hz: ~2.5 ms per period), the setpoint should not wait.
            if (tick := self._due_tick(clock, sched)) is not None:
                yield tick
            for s in bus.poll():
                yield self._remember(ZenohIn(s.t, s.key, s.payload))
            for p in bus.poll_presence():
                yield self._remember(ZenohIn(p.t, p.key, b"", "put" if p.alive else "delete"))
            if (tick := self._due_tick(clock, sched)) is not None:
                yield tick
                continue
            if self.sink is not None:
                self.sink.flush()  # idle: now the log (SendFirst)
            link.wait(max(0.0, min(wall_delay(clock, sched.next_tick() - clock.now()), 0.2)))

    def _due_tick(self, clock: Clock, sched: TickScheduler) -> TickIn | None:
        """The control tick, if it is due now (and marked taken), else None."""
        now = clock.now()
        if now < sched.next_tick():
            return None
        sched.ticked(now)
        tick = TickIn(now)
        self._remember(tick)
        return tick

    def _remember(self, record: Inbound) -> Inbound:
        self._last = record
        return record

    def _send(self, outputs: Sequence[MavlinkOut | ZenohOut]) -> None:
        assert self.bus is not None and self.link is not None
        for out in outputs:
            if isinstance(out, MavlinkOut):
                self.link.send(out.data)
            else:
                self.bus.put(out.key, out.data, self._kinds.get(out.key))

    def _observe(self, step: Any, core: Any, sched: TickScheduler) -> None:
        setpoint = False
        for out in step.outputs:
            if isinstance(out, CoreOut):
                cmd = out.command
                setpoint = setpoint or isinstance(cmd, vh.VelocitySetpoint)
                if isinstance(cmd, (vh.SetMode, vh.Arm, vh.VelocitySetpoint)):
                    self._commanded = True
            elif isinstance(out, LogOut):
                _say(self.who, f"t={out.t:.2f} [{out.level}] {out.text}")
        if isinstance(step.input, TickIn):
            sched.observed(step.input.t, core.phase is Phase.APPROACH, setpoint)
        elif any(isinstance(event, vh.GlobalPosition) for event in step.events):
            sched.position(step.input.t)

    # ------------------------------------------------------------ shutdown
    def _shutdown(self, core: Any, codecs: Any, clock: Clock) -> None:
        """Command HOLD on the way out (see the module doc for when not)."""
        name = signal.Signals(self.stop.signum).name if self.stop.signum else "stop"
        hb = codecs.mavlink.last_heartbeat
        if core.phase is Phase.OVERRIDDEN:
            _say(self.who, f"{name}: not commanding HOLD: {core.reason}")
            return
        if hb is None:
            _say(self.who, f"{name}: no autopilot heartbeat ever: nothing to hold")
            return
        if not self._commanded and hb.mode != vh.RoverMode.GUIDED:
            _say(self.who, f"{name}: never commanded the vehicle and it is in {hb.mode_name}: left alone")
            return
        session = self._shell_session()
        t = clock.now()
        frames = []
        own = core.own.estimate(t)
        if core.phase is Phase.APPROACH and own is not None and math.isfinite(own.yaw_rad):
            from tugswarm.core.frames import yaw_to_compass

            frames.append(session.encode(vh.VelocitySetpoint(vel_east_mps=0.0, vel_north_mps=0.0,
                                                             yaw_ned_rad=yaw_to_compass(own.yaw_rad))))
        deadline, resend = time.monotonic() + _HOLD_CONFIRM_S, -math.inf
        confirmed = False  # by a heartbeat received after our first HOLD (it may already be in HOLD: say so again)
        taken_by: str | None = None  # a mode neither ours nor HOLD, seen while resending: a human's, left alone
        while not confirmed and taken_by is None and time.monotonic() < deadline and not self.stop.forced:
            if time.monotonic() >= resend:
                frames.append(session.encode(_HOLD))
                for frame in frames:
                    self._send_logged(clock.now(), frame)
                frames, resend = [], time.monotonic() + _HOLD_RESEND_S
            self._drain_link(core, codecs, 0.05)
            last = codecs.mavlink.last_heartbeat
            confirmed = last is not None and last.t > t and last.mode == vh.RoverMode.HOLD
            if last is not None and last.t > t and last.mode not in (vh.RoverMode.HOLD, hb.mode):
                taken_by = last.mode_name
        if taken_by is not None:
            _say(self.who, f"{name}: commanded HOLD, then the mode changed to {taken_by}: a human's; stopped resending")
            return
        verdict = "the autopilot reports HOLD" if confirmed else "HOLD not confirmed by a heartbeat"
        _say(self.who, f"{name}: commanded HOLD (phase {core.phase.name.lower()}): {verdict}")

    def _shell_session(self) -> Any:
        """A MAVLink session of the shell's own for HOLD on the way out (own sequence numbers: the pump's
        must stay as replay will rebuild it)."""
        from tugswarm.codec.mavlink import MavlinkSession

        return MavlinkSession(vehicle_sysid=self.tug.sysid, link_timeout_s=self.config.timeouts.link_s)

    def _send_logged(self, t: float, frame: bytes) -> None:
        assert self.link is not None
        self.link.send(frame)
        if self.recorder is not None:
            self.recorder.shell_tx(t, frame)

    def _drain_link(self, core: Any, codecs: Any, wait_s: float) -> None:
        """Read the autopilot during shutdown: through the pump (the mission log stays replayable; no ticks)."""
        from tugswarm.loop import pump

        assert self.link is not None
        self.link.wait(wait_s)
        chunks = [MavlinkIn(t, data) for t, data in self.link.recv()]
        for _step in pump(core, codecs, chunks, sink=self.recorder):
            pass

    def _close(self) -> None:
        for closer in (self.recorder, self.link, self.bus):
            if closer is not None:
                try:
                    closer.close()
                except Exception as err:  # keep closing the others: an unclosed zenoh session hangs exit
                    _say(self.who, f"closing {type(closer).__name__}: {err}")


def _default_log_dir(config: FleetConfig, config_path: str) -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return Path(config.run.runs_dir) / f"{stamp}-{Path(config_path).stem}"


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry (see the module doc)."""
    from tugswarm.cli import help_description
    parser = argparse.ArgumentParser(prog="tugswarm tug", description=help_description(__doc__))
    parser.add_argument("config", help="fleet config (TOML)")
    parser.add_argument("--id", required=True, help="this tug's id in the config")
    parser.add_argument("--log-dir", default=None,
                        help="run directory, logs in DIR/tugs/<id>/ (DIR may also be RUN_DIR/tugs/<id> itself); "
                             "default runs/<UTC>-<config>")
    parser.add_argument("--clock", choices=CLOCKS, default="monotonic",
                        help="monotonic seconds (one machine), the SITL's sim clock (tugswarm/<fleet>/clock), "
                             "or wall = UNIX time (a fleet on several NTP-synced machines)")
    parser.add_argument("--restart", type=int, default=None, help="restart number (mission-<n>.mcap); default: first free")
    parser.add_argument("--clock-wait", type=float, default=30.0, help="seconds to wait for the first sim clock message")
    args = parser.parse_args(argv)
    try:
        config = load_config(args.config)
        tug = config.tug(args.id)
        parse_address(tug.mavlink or "")
    except ConfigError as err:
        print(f"tugswarm tug: {err}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as err:  # the address: name the key it came from
        print(f"tugswarm tug: {args.config}: tugs[{config.tug_index(args.id)}].mavlink: {err}", file=sys.stderr)
        return EXIT_USAGE
    log_dir = Path(args.log_dir) if args.log_dir else _default_log_dir(config, args.config)
    return TugDaemon(config, args.id, log_dir=log_dir, clock=args.clock, restart=args.restart,
                     clock_wait_s=args.clock_wait).run()


if __name__ == "__main__":
    sys.exit(main())
