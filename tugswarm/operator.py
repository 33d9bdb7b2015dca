"""``tugswarm fleet start|hold|resume|abort|status CONFIG [--tug ID]``: operator commands over zenoh.

A short-lived zenoh session in the fleet's topology (`tugswarm.zenoh_plan`, role ``operator``):

- ``start``, ``hold``, ``resume``, ``abort``: wait (``--wait``, default 5 s) until every addressed
  tug's liveliness token is seen, then put one `FleetCommand` on ``tugswarm/<fleet>/cmd`` with
  congestion control BLOCK (a dropped "hold" matters), three times 0.2 s apart (each tug acts on an
  (issuer, t, seq) once, so repeats are harmless and survive a lost sample), then show the status
  table. Exit 0 when every addressed tug was there, 1 otherwise (the command still went out).
- ``status``: listen for ``--listen`` seconds (default 2) to the tugs' status and state, the barge
  bridge's status and the SITL's truth, and print one table. Exit 0.

The issuer is ``op-<host hash>-<pid>`` (unique per invocation; ``t`` is this machine's monotonic
time), so operators on two machines never shadow each other's commands.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import socket
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import zenoh

from tugswarm.codec import payloads
from tugswarm.codec.errors import DecodeError
from tugswarm.config import ConfigError, FleetConfig, load_config
from tugswarm.core.messages import FleetCommand, FleetCommandKind, Health, Phase, SitlTruth, TugState, TugStatus
from tugswarm.shell import StopFlag, open_bus
from tugswarm.zenoh_plan import plan

__all__ = ["main", "FleetView", "send_command", "collect", "format_table"]

BRIDGE_PHASE_NAMES = {Phase.CONNECTING: "connecting", Phase.WAITING: "waiting", Phase.APPROACH: "publishing",
                      Phase.FAULT: "stale"}
"""`tugswarm.core.bridge.BRIDGE_PHASE_NAMES` (a test checks they agree): not imported from there, because
that pulls in the EKF and scipy, seconds of CPU for a command-line tool on a busy machine."""

_KINDS = {"start": FleetCommandKind.START, "hold": FleetCommandKind.HOLD, "resume": FleetCommandKind.RESUME,
          "abort": FleetCommandKind.ABORT}


def _issuer() -> str:
    host = hashlib.sha1(socket.gethostname().encode()).hexdigest()[:4]
    return f"op-{host}-{os.getpid() % 10_000_000}"


@dataclass
class FleetView:
    """What one listening window saw."""

    status: dict[str, TugStatus] = field(default_factory=dict)
    state: dict[str, TugState] = field(default_factory=dict)
    alive: dict[str, bool] = field(default_factory=dict)
    """``"<role>/<id>"`` -> present."""
    barge: TugStatus | None = None
    truth: SitlTruth | None = None
    received_at: dict[str, float] = field(default_factory=dict)
    undecodable: int = 0


def collect(bus: Any, config: FleetConfig, seconds: float, view: FleetView | None = None,
            until: Any = None) -> FleetView:
    """Drain the bus into a `FleetView` for ``seconds`` (or until ``until(view)`` is true)."""
    from tugswarm.barge_bridge import barge_status_key

    fleet = config.fleet.name
    view = view or FleetView()
    barge_key, truth_key = barge_status_key(fleet), payloads.truth_key(fleet)
    deadline = time.monotonic() + seconds
    while True:
        for p in bus.poll_presence():
            parsed = payloads.parse_alive_key(p.key)
            if parsed is not None:
                view.alive[f"{parsed[1]}/{parsed[2]}"] = p.alive
        for s in bus.poll():
            try:
                if s.key == barge_key:
                    view.barge = payloads.decode("tug-status", s.payload)  # type: ignore[assignment]
                elif s.key == truth_key:
                    view.truth = payloads.decode("sitl-truth", s.payload)  # type: ignore[assignment]
                else:
                    parsed = payloads.parse_tug_key(s.key)
                    if parsed is None or parsed[2] not in ("state", "status"):
                        continue
                    msg = payloads.decode(f"tug-{parsed[2]}", s.payload)
                    getattr(view, parsed[2])[parsed[1]] = msg
                    view.received_at[parsed[1]] = time.monotonic()
            except DecodeError:
                view.undecodable += 1
        if (until is not None and until(view)) or time.monotonic() >= deadline:
            return view
        time.sleep(0.05)


def _subscribe_all(bus: Any, config: FleetConfig) -> None:
    from tugswarm.barge_bridge import barge_status_key

    fleet = config.fleet.name
    bus.subscribe(payloads.tug_key_pattern(fleet, "status"), capacity=256)
    bus.subscribe(payloads.tug_key_pattern(fleet, "state"), capacity=1024)
    bus.subscribe(barge_status_key(fleet), capacity=16)
    bus.subscribe(payloads.truth_key(fleet), capacity=16)
    bus.watch(payloads.alive_pattern(fleet, "*"))


def _health(h: Health) -> str:
    return "ok" if not h else "+".join(f.name.lower() for f in Health if f in h)


def format_table(config: FleetConfig, view: FleetView) -> str:
    """The status table: one row per configured tug, then the barge bridge and the SITL truth."""
    truth = {g.tug_id: g for g in view.truth.tugs} if view.truth is not None else {}
    rows = [("tug", "alive", "phase", "health", "drop", "rej", "stale", "attached", "reason")]
    for tug in config.tugs:
        st, alive = view.status.get(tug.id), view.alive.get(f"tug/{tug.id}")
        state = view.state.get(tug.id)
        att = "yes" if state is not None and state.attached else ("no" if state is not None else "?")
        if tug.id in truth:
            att += " (sitl: yes)" if truth[tug.id].attached else " (sitl: no)"
        if st is None:
            rows.append((tug.id, {True: "yes", False: "GONE", None: "?"}[alive], "-", "-", "-", "-", "-", att, "no status received"))
        else:
            rows.append((tug.id, {True: "yes", False: "GONE", None: "?"}[alive], st.phase.name.lower(), _health(st.health),
                         str(st.dropped), str(st.rejected), str(st.stale), att, st.reason))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r[:-1], widths)) + "  " + r[-1] for r in rows]
    b = view.barge
    if b is not None:
        lines.append(f"barge bridge: {BRIDGE_PHASE_NAMES.get(Phase(b.phase), b.phase.name.lower())} ({b.reason}), "
                     f"dropped {b.dropped}, rejected {b.rejected}, stale {b.stale}")
    else:
        lines.append("barge bridge: no status received")
    if view.truth is not None:
        n_att = sum(g.attached for g in view.truth.tugs)
        lines.append(f"sitl: t={view.truth.t:.1f} s, attached {n_att}/{len(view.truth.tugs)}, incidents {view.truth.incidents}")
    if view.undecodable:
        lines.append(f"({view.undecodable} undecodable samples ignored)")
    return "\n".join(lines)


def send_command(bus: Any, config: FleetConfig, kind: FleetCommandKind, *, target: str = "", wait_s: float = 5.0,
                 issuer: str | None = None, repeats: int = 3,
                 view: FleetView | None = None) -> tuple[FleetCommand, list[str]]:
    """Wait for the addressed tugs' tokens, then put the command (reliable, repeated).

    Returns:
        The command sent, and the ids of addressed tugs whose token was never seen.
    """
    fleet = config.fleet.name
    wanted = [target] if target else [t.id for t in config.tugs]
    view = collect(bus, config, wait_s, view, until=lambda v: all(v.alive.get(f"tug/{i}") for i in wanted))
    missing = [i for i in wanted if not view.alive.get(f"tug/{i}")]
    pub = bus.declare_publisher(payloads.cmd_key(fleet), "fleet-cmd", reliable=True)
    deadline = time.monotonic() + 1.0
    while not pub.matching_status.matching and time.monotonic() < deadline:
        time.sleep(0.02)  # a subscriber seen by liveliness may take a moment to match our publisher
    cmd = FleetCommand(kind=kind, seq=1, t=time.monotonic(), issuer=issuer or _issuer(), target=target)
    data = payloads.encode(cmd)
    for i in range(repeats):
        pub.put(data)
        if i + 1 < repeats:
            time.sleep(0.2)
    return cmd, missing


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry (see the module doc)."""
    from tugswarm.cli import help_description
    parser = argparse.ArgumentParser(prog="tugswarm fleet", description=help_description(__doc__))
    parser.add_argument("action", choices=(*_KINDS, "status"))
    parser.add_argument("config", help="fleet config (TOML)")
    parser.add_argument("--tug", default="", help="address one tug (default: the whole fleet)")
    parser.add_argument("--wait", type=float, default=5.0, help="seconds to wait for the tugs' liveliness tokens")
    parser.add_argument("--listen", type=float, default=2.0, help="seconds to listen for status")
    parser.add_argument("--issuer", default=None, help="issuer id (default op-<host>-<pid>)")
    args = parser.parse_args(argv)
    try:
        config = load_config(args.config)
        if args.tug:
            config.tug(args.tug)
    except ConfigError as err:
        print(f"tugswarm fleet: {err}", file=sys.stderr)
        return 2
    stop = StopFlag()
    try:
        bus = open_bus(plan(config, "operator"), stop, retry_s=min(args.wait, 5.0))
    except zenoh.ZError as err:
        print(f"tugswarm fleet: cannot open zenoh: {err}", file=sys.stderr)
        return 3
    with bus:
        _subscribe_all(bus, config)
        if args.action == "status":
            view = collect(bus, config, args.listen)
            print(format_table(config, view))
            return 0
        view = FleetView()
        cmd, missing = send_command(bus, config, _KINDS[args.action], target=args.tug, wait_s=args.wait,
                                    issuer=args.issuer, view=view)
        who = args.tug or f"fleet {config.fleet.name}"
        print(f"sent {args.action.upper()} to {who} (issuer {cmd.issuer}, t={cmd.t:.3f})")
        if missing:
            print(f"WARNING: no liveliness token from {', '.join(missing)} within {args.wait:g} s", file=sys.stderr)
        print(format_table(config, collect(bus, config, args.listen, view)))
        return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
