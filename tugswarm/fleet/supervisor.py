"""The launch's process supervisor: spawn, merge output, restart per policy, stop, check ports.

Each child (`tugswarm.fleet.plan.ProcessSpec`) is started with `subprocess.Popen` in a **new
session** (so the terminal's Ctrl-C reaches only the launcher, which stops the children in its own
order, and so a signal to the child's process group also reaches anything it spawned), stdin from
``/dev/null``, stdout and stderr merged into one pipe. A reader thread per child prefixes each line
with ``[name]`` and writes it to the launcher's output under one lock, so lines never interleave
mid-line. `subprocess` forks and immediately execs (no Python runs in the child), so spawning after
the launcher opened its own zenoh session is safe (the zenoh fork pitfall is about a forked
interpreter that goes on using zenoh).

Restart policy (``[run] restart``, ``max_restarts``): with ``on-failure`` a restartable child that
exits with a status other than 0 (done) or 2 (a usage error: restarting cannot help) is started
again, at most ``max_restarts`` times; the tug daemon then picks the next free ``mission-<n>.mcap``
by itself. Every exit and restart is an `Event` for the launcher to show and record.

Stopping (`Supervisor.stop`): groups in the given order (the launcher passes: tugs, then the barge
bridge, then the SITL, then the router); within a group SIGTERM to every process group at once,
wait up to ``term_s``, then SIGKILL what is left and wait again. `wait_ports_free` then polls until
every planned port binds again.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal, TextIO

from tugswarm.fleet.plan import Port, ProcessSpec

__all__ = ["Supervisor", "Child", "Event", "port_free", "busy_ports", "wait_ports_free", "NO_RESTART_STATUSES"]

NO_RESTART_STATUSES = (0, 2)
"""Exit statuses never restarted: a clean exit, a usage/config error."""


@dataclass(frozen=True, slots=True)
class Event:
    """Something the supervisor saw."""

    name: str
    kind: Literal["exited", "restarted", "gave-up"]
    status: int | None
    text: str


@dataclass
class Child:
    spec: ProcessSpec
    proc: subprocess.Popen[bytes] | None = None
    restarts: int = 0
    statuses: list[int] = field(default_factory=list)
    """Exit statuses so far (negative: killed by that signal)."""
    reader: threading.Thread | None = None
    stopping: bool = False
    done: bool = False
    """Exited and not to be restarted."""

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None


class Supervisor:
    """Runs the children of one launch (see the module doc).

    Args:
        specs: the planned processes, in start order.
        restart: ``never`` or ``on-failure``.
        max_restarts: per child.
        out: where prefixed output goes (the launcher's stdout).
        env: the base environment (default: the launcher's).
    """

    def __init__(self, specs: Sequence[ProcessSpec], *, restart: str = "on-failure", max_restarts: int = 3,
                 out: TextIO, env: dict[str, str] | None = None) -> None:
        self.children = [Child(s) for s in specs]
        self.restart = restart
        self.max_restarts = max_restarts
        self.out = out
        self.env = dict(os.environ if env is None else env)
        self._lock = threading.Lock()
        self._width = max((len(s.name) for s in specs), default=4)

    # ------------------------------------------------------------------ output
    def say(self, name: str, text: str) -> None:
        """Write one prefixed line (thread-safe)."""
        with self._lock:
            self.out.write(f"[{name:<{self._width}}] {text}\n")
            self.out.flush()

    def _pump_output(self, child: Child, proc: subprocess.Popen[bytes]) -> None:
        assert proc.stdout is not None
        for raw in iter(proc.stdout.readline, b""):
            self.say(child.spec.name, raw.decode("utf-8", "replace").rstrip("\n"))
        proc.stdout.close()

    # ------------------------------------------------------------------ start / poll
    def _spawn(self, child: Child) -> None:
        env = {**self.env, **child.spec.env_dict()}
        if child.restarts:
            env["TUGSWARM_RESTART"] = str(child.restarts)
        proc = subprocess.Popen(list(child.spec.argv), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, env=env, start_new_session=True, close_fds=True)
        child.proc = proc
        child.reader = threading.Thread(target=self._pump_output, args=(child, proc), daemon=True,
                                        name=f"out-{child.spec.name}")
        child.reader.start()

    def start(self, names: Iterable[str] | None = None) -> None:
        """Start the children (all, or those named), in plan order."""
        wanted = None if names is None else set(names)
        for child in self.children:
            if child.proc is None and (wanted is None or child.spec.name in wanted):
                self._spawn(child)

    def child(self, name: str) -> Child:
        for c in self.children:
            if c.spec.name == name:
                return c
        raise KeyError(name)

    def poll(self) -> list[Event]:
        """Reap exited children; restart per policy. Call it often (every launcher loop)."""
        events = []
        for child in self.children:
            proc = child.proc
            if proc is None or child.done or child.stopping or proc.poll() is None:
                continue
            status = int(proc.returncode)
            child.statuses.append(status)
            how = f"killed by {signal.Signals(-status).name}" if status < 0 else f"exited with status {status}"
            events.append(Event(child.spec.name, "exited", status, f"{child.spec.name} {how}"))
            can = child.spec.restartable and self.restart == "on-failure" and status not in NO_RESTART_STATUSES
            if can and child.restarts < self.max_restarts:
                child.restarts += 1
                self._join_reader(child)
                self._spawn(child)
                events.append(Event(child.spec.name, "restarted", status,
                                    f"{child.spec.name} restarted ({child.restarts}/{self.max_restarts})"))
            else:
                child.done = True
                if can:
                    events.append(Event(child.spec.name, "gave-up", status,
                                        f"{child.spec.name}: {self.max_restarts} restarts used, not restarting"))
        return events

    # ------------------------------------------------------------------ stop
    @staticmethod
    def _signal(child: Child, signum: int) -> None:
        if child.proc is None or child.proc.poll() is not None:
            return
        try:
            os.killpg(child.proc.pid, signum)  # its own session: pgid == pid
        except ProcessLookupError:
            pass
        except PermissionError:
            child.proc.send_signal(signum)

    def _join_reader(self, child: Child, timeout_s: float = 2.0) -> None:
        if child.reader is not None:
            child.reader.join(timeout_s)

    def stop(self, groups: Sequence[Sequence[str]], *, term_s: float = 6.0, kill_s: float = 3.0) -> list[str]:
        """Stop every child, group by group (SIGTERM, then SIGKILL after ``term_s``).

        Children not named in any group are stopped last. Returns one line per child that had to be
        killed (empty when every child exited on SIGTERM).
        """
        named = [n for g in groups for n in g]
        rest = [c.spec.name for c in self.children if c.spec.name not in named]
        killed = []
        for group in [*groups, rest]:
            members = [self.child(n) for n in group]
            for c in members:
                c.stopping = True
                self._signal(c, signal.SIGTERM)
            deadline = time.monotonic() + term_s
            for c in members:
                if c.proc is not None:
                    try:
                        c.proc.wait(max(0.0, deadline - time.monotonic()))
                    except subprocess.TimeoutExpired:
                        pass
            for c in members:
                if c.alive():
                    killed.append(f"{c.spec.name} (pid {c.pid}) ignored SIGTERM for {term_s:g} s: SIGKILL")
                    self._signal(c, signal.SIGKILL)
            for c in members:
                if c.proc is not None:
                    try:
                        c.proc.wait(kill_s)
                    except subprocess.TimeoutExpired:
                        killed.append(f"{c.spec.name} (pid {c.pid}) survived SIGKILL")
                    else:
                        c.statuses.append(int(c.proc.returncode))
                self._join_reader(c)
                c.done = True
        return killed

    def pids(self) -> list[int]:
        """Every pid this supervisor ever started and still knows about (for leak checks)."""
        return [c.pid for c in self.children if c.pid is not None]

    def alive_names(self) -> list[str]:
        return [c.spec.name for c in self.children if c.alive()]


def port_free(port: Port) -> bool:
    """True when ``port`` can be bound now (TCP with SO_REUSEADDR, as a server binds it)."""
    kind = socket.SOCK_STREAM if port.proto == "tcp" else socket.SOCK_DGRAM
    with socket.socket(socket.AF_INET, kind) as s:
        if port.proto == "tcp":
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((port.host, port.port))
        except OSError:
            return False
    return True


def busy_ports(ports: Iterable[Port]) -> list[Port]:
    return [p for p in ports if not port_free(p)]


def wait_ports_free(ports: Iterable[Port], timeout_s: float = 5.0) -> list[Port]:
    """Poll until every port binds (or ``timeout_s``); returns those still bound."""
    ports = list(ports)
    deadline = time.monotonic() + timeout_s
    while True:
        busy = busy_ports(ports)
        if not busy or time.monotonic() >= deadline:
            return busy
        time.sleep(0.1)
