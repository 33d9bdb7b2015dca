"""A live launch: the planned processes under the supervisor, watched over the fleet's zenoh.

`LiveLaunch.run` (called by ``tugswarm launch``; the module doc there says what a launch does):

1. check that every planned port is free (else `LaunchError`: nothing is started);
2. start the children in plan order, then open the launcher's own zenoh session (the ``launcher``
   role of `tugswarm.zenoh_plan`), follow the SITL's sim clock, subscribe to every tug's status
   and state, the barge bridge's status and the SITL truth;
3. loop every 50 ms: feed the `FleetMonitor`, reap children (restarts), send START once every tug
   reports WAITING, with a SITL at a fixed sim time (`tugswarm.fleet.pacing.start_time`: 5.06 s, or
   the next whole second + 0.06 s if the fleet was ready later; the loop then wakes on time) (re-sent, identical, every second while a tug still waits: a tug acts on one
   (issuer, t, seq) once), end on grasp / sim timeout / a stop signal / the SITL dying, print the
   status line about every second;
4. on every exit path (``finally``): the fleet HOLD command (reliable, three times), a short wait
   for the tugs to leave APPROACH, then `Supervisor.stop` group by group (tugs, bridge, SITL,
   router), close the session, and wait for every planned port to bind again.

The launch record it returns goes to ``launch.json``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, TextIO

from tugswarm.codec import payloads
from tugswarm.codec.errors import DecodeError
from tugswarm.core.messages import FleetCommand, FleetCommandKind, Phase
from tugswarm.fleet import rundir
from tugswarm.fleet.pacing import START_TOLERANCE_S, start_time
from tugswarm.fleet.plan import LaunchOptions, fleet_ports, plan
from tugswarm.fleet.status import ISSUER, FleetMonitor
from tugswarm.fleet.supervisor import Supervisor, busy_ports, wait_ports_free

__all__ = ["LiveLaunch", "LaunchError", "STOP_ORDER"]

STOP_ORDER = ("tug", "barge", "sitl", "router")
"""Roles in stopping order: the daemons hold their tugs while the SITL still listens."""

_POLL_S = 0.05


class LaunchError(RuntimeError):
    """The launch cannot start (a port in use...): nothing was started."""


_HOLD_WAIT_S = 3.0
_STANDSTILL_S = 30.0


class LiveLaunch:
    def __init__(self, cfg: Any, run_dir: Path, config_path: Path, *, speed: float, stop: Any, out: TextIO,
                 sync: bool = True,
                 show_status: bool = True, python: str | None = None, startup_s: float = 60.0) -> None:
        import sys

        self.cfg, self.run_dir, self.stop, self.out, self.show_status = cfg, run_dir, stop, out, show_status
        self.speed = speed
        self.specs = plan(cfg, str(config_path), str(run_dir), LaunchOptions(python=python or sys.executable, speed=speed,
                                                                                  sync=sync))
        self.ports = fleet_ports(cfg, self.specs)
        self.monitor = FleetMonitor(cfg)
        self.sim = cfg.sitl.enabled
        self.startup_s = startup_s
        self.sup: Supervisor | None = None
        self.bus: Any = None
        self.clock: Any = None
        self.events: list[dict[str, Any]] = []
        self._cmd_seq = 0
        self._start_cmd: bytes | None = None
        self._start_at: float | None = None

    # ------------------------------------------------------------------ helpers
    def say(self, text: str) -> None:
        if self.sup is not None:
            self.sup.say("launch", text)
        else:
            print(f"[launch] {text}", file=self.out, flush=True)

    def now(self) -> float | None:
        """Fleet time: sim time under the SITL's clock (None before its first message), else monotonic."""
        if self.clock is None:
            return None
        if self.sim and not self.clock.ready:
            return None
        return float(self.clock.now())

    def _open_bus(self) -> None:
        from tugswarm import zenoh_plan
        from tugswarm.barge_bridge import barge_status_key
        from tugswarm.shell import open_bus
        from tugswarm.transport.clock import FLEET_MAX_AHEAD_S, MonotonicClock, SimClockFollower

        fleet = self.cfg.fleet.name
        self.clock = SimClockFollower(holdover_s=1.0, max_ahead_s=FLEET_MAX_AHEAD_S) if self.sim else MonotonicClock()
        # the bus stamps samples with a wall clock (the monitor is fed fleet time by `_drain`), so
        # draining works before the first sim clock message
        self.bus = bus = open_bus(zenoh_plan.plan(self.cfg, "launcher"), self.stop, clock=MonotonicClock(), retry_s=30.0)
        if self.sim:
            self.clock.subscribe(bus.session, payloads.clock_key(fleet))
        bus.subscribe(payloads.tug_key_pattern(fleet, "status"), capacity=1024)
        bus.subscribe(payloads.tug_key_pattern(fleet, "state"), capacity=4096)
        bus.subscribe(barge_status_key(fleet), capacity=64)
        bus.subscribe(payloads.truth_key(fleet), capacity=64)
        bus.subscribe(payloads.barge_pose_key(fleet), capacity=64)  # positions without a SITL (status line)
        bus.declare_publisher(payloads.cmd_key(fleet), "fleet-cmd", reliable=True)
        bus.declare_token(payloads.alive_key(fleet, "launcher", ISSUER))
        self._kinds = {payloads.truth_key(fleet): "sitl-truth", barge_status_key(fleet): "tug-status",
                       payloads.barge_pose_key(fleet): "barge-pose"}

    def _drain(self) -> None:
        t = self.now()
        for s in self.bus.poll():
            kind = self._kinds.get(s.key)
            if kind is None:
                parsed = payloads.parse_tug_key(s.key)
                if parsed is None or parsed[2] not in ("state", "status"):
                    continue
                kind = f"tug-{parsed[2]}"
            try:
                msg = payloads.decode(kind, s.payload)
            except DecodeError:
                continue
            self.monitor.on_message(msg, t if t is not None else 0.0)

    def command(self, kind: FleetCommandKind) -> bytes:
        """Put one fleet command (reliable); returns its payload (to repeat it identically)."""
        self._cmd_seq += 1
        t = self.now()
        msg = FleetCommand(kind=kind, seq=self._cmd_seq, t=t if t is not None else 0.0, issuer=ISSUER)
        data = payloads.encode(msg)
        self.bus.put(payloads.cmd_key(self.cfg.fleet.name), data, "fleet-cmd")
        self.say(f"{kind.name} sent (t={msg.t:.2f} s)")
        return data

    def _start_due(self, now: float) -> bool:
        """The fleet is ready: is it time for START? With a SITL, at a fixed sim time (`pacing.start_time`)."""
        if not self.sim:
            return True
        if self._start_at is None:
            self._start_at = start_time(now)
            self.say(f"fleet ready at t={now:.2f} s; START at t={self._start_at:.2f} s")
        return now >= self._start_at - START_TOLERANCE_S  # the SITL stands at the instant (StartHold)

    def _poll_wait(self, now: float | None) -> float:
        """Wall seconds until the next loop: _POLL_S, or less to send START on time (X = 5: 0.25 sim s per poll)."""
        if self._start_at is None or self._start_cmd is not None or now is None:
            return _POLL_S
        from tugswarm.shell import wall_delay

        return min(_POLL_S, max(wall_delay(self.clock, self._start_at - now), 0.0005))

    def _sim_time(self) -> float | None:
        truth = self.monitor.truth
        return truth.t if truth is not None else self.now()

    # ------------------------------------------------------------------ run
    def run(self) -> dict[str, Any]:
        busy = busy_ports(self.ports)
        if busy:
            raise LaunchError(f"port(s) in use: {', '.join(map(str, busy))} (another fleet running? move sitl.base_port / "
                      "zenoh.base_port)")
        cfg = self.cfg
        self.sup = Supervisor(self.specs, restart=cfg.run.restart, max_restarts=cfg.run.max_restarts, out=self.out)
        wall0 = time.monotonic()
        reason, start_t, end_t = "timeout", None, None
        timeout = cfg.run.timeout_s
        # --speed is an upper bound (the SITL waits for late daemons), so the guard assumes real time at
        # worst; a sim clock that stops altogether is caught sooner by the stand-still guard below
        wall_limit = wall0 + self.startup_s + 2.0 * timeout / (min(self.speed, 1.0) if self.sim else 1.0)
        last_sim, last_move = None, time.monotonic()
        try:
            self.sup.start()
            self._open_bus()
            self.say(f"started {len(self.specs)} processes: {', '.join(s.name for s in self.specs)}")
            next_line = time.monotonic()
            next_start_repeat = 0.0
            while True:
                self._drain()
                for ev in self.sup.poll():
                    self.say(ev.text)
                    self.monitor.extra_warnings.append(ev.text)
                    self.events.append({"wall_s": round(time.monotonic() - wall0, 3), "name": ev.name,
                                        "kind": ev.kind, "status": ev.status})
                if self.sup.child("sitl").done if self.sim else False:
                    reason = "failed"
                    self.say("the SITL exited: ending the launch")
                    break
                now = self.now()
                if start_t is None and now is not None and self.monitor.all_in(Phase.WAITING) and self._start_due(now):
                    self._start_cmd = self.command(FleetCommandKind.START)
                    start_t = now
                    next_start_repeat = time.monotonic() + 1.0
                elif self._start_cmd is not None and time.monotonic() >= next_start_repeat:
                    if any(self.monitor.phase(i) is Phase.WAITING for i in self.monitor.ids):
                        self.bus.put(payloads.cmd_key(cfg.fleet.name), self._start_cmd, "fleet-cmd")
                    next_start_repeat = time.monotonic() + 1.0
                sim_t = self._sim_time()
                if start_t is not None and self.monitor.grasped():
                    reason = "grasp"
                    break
                if self.sim and sim_t is not None and sim_t >= timeout:
                    break
                if not self.sim and time.monotonic() - wall0 >= timeout:
                    break
                if time.monotonic() >= wall_limit:
                    self.say(f"wall-clock limit reached ({wall_limit - wall0:.0f} s): the sim is far behind")
                    break
                if sim_t != last_sim:
                    last_sim, last_move = sim_t, time.monotonic()
                elif sim_t is not None and time.monotonic() - last_move > _STANDSTILL_S:
                    self.say(f"the sim clock has not moved for {_STANDSTILL_S:g} s of wall time: ending the launch")
                    break
                if self.stop:
                    reason = "interrupted"
                    break
                if self.show_status and time.monotonic() >= next_line:
                    self.say(self.monitor.line(now if now is not None else 0.0))
                    self.monitor.extra_warnings.clear()
                    next_line = time.monotonic() + 1.0
                time.sleep(self._poll_wait(now))
            end_t = self._sim_time()
        except Exception as err:  # a launcher bug or a dead zenoh: still HOLD, stop and summarise
            import traceback

            reason, end_t = "failed", self._sim_time()
            self.say(f"launcher error: {type(err).__name__}: {err}\n{traceback.format_exc()}")
        finally:
            killed, left = self._shutdown()
        final_t = self._sim_time()
        rundir.write_statuses(self.run_dir, self.monitor.statuses)
        restarts = {c.spec.name: c.restarts for c in self.sup.children if c.restarts}
        pacing_path = self.run_dir / "sitl" / "pacing.json"  # the SITL node's: speed achieved, waits for daemons
        pacing = rundir.read_json(pacing_path) if pacing_path.exists() else None
        if pacing is not None:
            pacing = {k: pacing.get(k) for k in ("sim_per_wall", "stalls", "held_wall_s", "stalls_by_source")}
        return {"mode": "live", "speed": self.speed, "pacing": pacing, "reason": reason, "start_t_s": start_t, "end_t_s": end_t,
                "final_t_s": final_t, "wall_time_s": round(time.monotonic() - wall0, 3), "restarts": restarts,
                "events": self.events, "killed": killed, "ports_left_bound": [str(p) for p in left],
                "pids": self.sup.pids(), "exits": {c.spec.name: c.statuses for c in self.sup.children}}

    def _shutdown(self) -> tuple[list[str], list[Any]]:
        """HOLD, stop every child in order, close, wait for the ports (never raises for a child)."""
        assert self.sup is not None
        if self.bus is not None:
            try:
                self.command(FleetCommandKind.HOLD)
                deadline = time.monotonic() + (0.5 if self.stop.forced else _HOLD_WAIT_S)
                repeat = time.monotonic() + 0.2
                while time.monotonic() < deadline:
                    self._drain()
                    if not any(self.monitor.phase(i) is Phase.APPROACH for i in self.monitor.ids):
                        break
                    if time.monotonic() >= repeat:
                        self.command(FleetCommandKind.HOLD)
                        repeat = time.monotonic() + 0.5
                    time.sleep(_POLL_S)
            except Exception as err:  # the children still have to be stopped
                self.say(f"HOLD command failed: {type(err).__name__}: {err}")
        groups = [[s.name for s in self.specs if s.role == role] for role in STOP_ORDER]
        term_s = 2.0 if self.stop.forced else 6.0
        killed = self.sup.stop([g for g in groups if g], term_s=term_s)
        for line in killed:
            self.say(line)
        if self.bus is not None:
            try:
                self._drain()  # the last statuses (HOLD) for statuses.jsonl
            except Exception as err:
                self.say(f"last drain failed: {type(err).__name__}: {err}")
            finally:
                self.bus.close()
        left = wait_ports_free(self.ports, timeout_s=10.0)
        if left:
            self.say(f"ports still bound after the launch: {', '.join(map(str, left))}")
        return killed, left
