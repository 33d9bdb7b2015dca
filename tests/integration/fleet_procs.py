"""Real processes for the daemon tests: the SITL, the barge bridge, tug daemons, an observer on zenoh.

Every process is ``sys.executable -m ...`` on loopback with its output in files under the test's
``tmp_path`` (no pipes to fill up); configs are temporary copies of ``configs/demo.toml`` with free
UDP (SITL) and TCP (zenoh) port blocks. `Fleet.close` stops whatever is still running: SIGTERM,
then SIGKILL after a grace period, so a failing test leaves no process and no bound port.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tests.ports import free_block  # re-exported: bench/ uses it

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONUNBUFFERED": "1", "MAVLINK20": "1", "MAVLINK_DIALECT": "ardupilotmega"}


def _toml_tugs(tugs: list[tuple[str, int, float, float, float]]) -> str:
    out = []
    for tug_id, sysid, x, y, yaw in tugs:
        out.append(f'[[tugs]]\nid = "{tug_id}"\nsysid = {sysid}\nstart_xy_m = [{x}, {y}]\nstart_yaw_deg = {yaw}\n')
    return "\n".join(out)


def with_law(demo_text: str, law: str) -> str:
    """``configs/demo.toml``'s text with ``[controller] law`` replaced; its ``[controller.law_options]`` are the
    capture law's, so another law runs on its defaults (as `ControllerSection.build_law` would choose)."""
    text = re.sub(r"^law = .*$", f'law = "{law}"', demo_text, count=1, flags=re.M)
    if law != "capture":
        text = re.sub(r"^\[controller\.law_options\][^\[]*", "", text, count=1, flags=re.M)
    return text


def write_config(tmp_path: Path, *, tugs: list[tuple[str, int, float, float, float]] | None = None,
                 law: str = "capture", vmax_mps: float | None = None, topology: str = "peer", extra: str = "",
                 name: str = "fleet.toml") -> Path:
    """A copy of ``configs/demo.toml`` on free ports, with its tugs, law, speed limit and zenoh topology replaced."""
    text = (ROOT / "configs" / "demo.toml").read_text()
    n = len(tugs) if tugs is not None else len(re.findall(r"^\[\[tugs\]\]", text, flags=re.M))
    udp = free_block(socket.SOCK_DGRAM, n + 1, 10)
    tcp = free_block(socket.SOCK_STREAM, n + 3)
    text = with_law(text, law)
    if vmax_mps is not None:
        text = re.sub(r"^vmax_mps = .*$", f"vmax_mps = {vmax_mps}", text, count=1, flags=re.M)
    text, k1 = re.subn(r"\[sitl\][^\[]*", f"[sitl]\nbase_port = {udp}\nport_stride = 10\n\n", text)
    text, k2 = re.subn(r"\[zenoh\][^\[]*", f'[zenoh]\ntopology = "{topology}"\nbase_port = {tcp}\n\n', text)
    assert k1 == 1 and k2 == 1
    if tugs is not None:
        text = re.sub(r"\[\[tugs\]\].*?(?=\n\[(?!\[))", _toml_tugs(tugs), text, count=1, flags=re.S)
    path = tmp_path / name
    path.write_text(text + "\n" + extra)
    return path


REALTIME_NICE = -10
"""Niceness of the simulated fleet's processes when the tests may set it (root). The SITL and the
daemons close a real-time control loop through the OS scheduler; on a 2-core machine shared with
CPU-bound batch jobs (load averages of 10-19 were seen) they were descheduled for up to a second,
the daemons braked late and tugs hit the barge. Together they use a fraction of one core, so
preempting batch work when they wake costs the others little. Not a product setting: a boat's
companion computer runs its daemon alone."""


def _realtime_priority() -> None:
    try:
        os.nice(REALTIME_NICE)
    except OSError:  # not permitted (not root): run at the default priority
        pass


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen
    out: Path
    err: Path

    def stdout(self) -> str:
        return self.out.read_text(errors="replace") if self.out.exists() else ""

    def stderr(self) -> str:
        return self.err.read_text(errors="replace") if self.err.exists() else ""

    def wait_for(self, pattern: str, timeout_s: float, where: str = "stdout") -> re.Match:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = re.search(pattern, self.stdout() if where == "stdout" else self.stderr(), flags=re.M)
            if m:
                return m
            if self.popen.poll() is not None:
                break
            time.sleep(0.1)
        raise AssertionError(f"{self.name}: no {pattern!r} in {where} (rc={self.popen.poll()})\n"
                             f"--- stdout\n{self.stdout()[-3000:]}\n--- stderr\n{self.stderr()[-3000:]}")

    def signal(self, signum: int) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(signum)

    def wait(self, timeout_s: float) -> int:
        return self.popen.wait(timeout=timeout_s)


@dataclass
class Fleet:
    """Processes of one test, stopped by `close` (tug daemons first, the SITL last)."""

    config: Path
    tmp: Path
    procs: dict[str, Proc] = field(default_factory=dict)

    @property
    def run_dir(self) -> Path:
        return self.tmp / "run"

    def spawn(self, name: str, *args: str, realtime: bool = True) -> Proc:
        out, err = self.tmp / f"{name}.out", self.tmp / f"{name}.err"
        popen = subprocess.Popen([sys.executable, *args], cwd=ROOT, env=ENV, stdout=out.open("w"),
                                 stderr=err.open("w"), stdin=subprocess.DEVNULL,
                                 preexec_fn=_realtime_priority if realtime else None)
        proc = Proc(name, popen, out, err)
        self.procs[name] = proc
        return proc

    def sitl(self, speed: float = 1.0, *extra: str) -> Proc:
        p = self.spawn("sitl", "-m", "sitl", str(self.config), "--zenoh", "--speed", f"{speed:g}",
                       "--truth-out", str(self.tmp / "truth.json"), *extra)
        p.wait_for(r"^\s+connect:", 60)
        return p

    def bridge(self, clock: str = "sim") -> Proc:
        return self.spawn("barge", "-m", "tugswarm.cli", "barge", str(self.config), "--clock", clock,
                          "--log-dir", str(self.run_dir))

    def tug(self, tug_id: str, clock: str = "sim") -> Proc:
        return self.spawn(tug_id, "-m", "tugswarm.cli", "tug", str(self.config), "--id", tug_id,
                          "--log-dir", str(self.run_dir), "--clock", clock)

    def fleet_cmd(self, *args: str, timeout_s: float = 180.0) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "tugswarm.cli", "fleet", *args, str(self.config)], cwd=ROOT,
                              env=ENV, capture_output=True, text=True, timeout=timeout_s)

    def close(self) -> dict[str, int | None]:
        """SIGTERM the tug daemons and wait (they command HOLD through the still running SITL), then the rest."""
        tugs = [n for n in self.procs if n not in ("sitl", "barge")]
        codes: dict[str, int | None] = {}
        for group in (tugs, [n for n in ("barge", "sitl") if n in self.procs]):
            for name in group:
                self.procs[name].signal(signal.SIGTERM)
            deadline = time.monotonic() + 15.0
            for name in group:
                p = self.procs[name].popen
                try:
                    codes[name] = p.wait(timeout=max(0.1, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    p.kill()
                    codes[name] = p.wait(timeout=5.0)
        return codes


class Observer:
    """A zenoh session of the ``operator`` role in the test process: statuses, states, presence, truth."""

    def __init__(self, config_path: Path) -> None:
        from tugswarm.config import load_config
        from tugswarm.operator import FleetView, _subscribe_all
        from tugswarm.transport.zenoh_bus import ZenohBus
        from tugswarm.zenoh_plan import plan

        self.config = load_config(config_path)
        p = plan(self.config, "operator")
        self.bus = ZenohBus.open(p.mode, p.listen, p.connect, p.lease_ms)
        _subscribe_all(self.bus, self.config)
        self.view = FleetView()
        self.phases: list[tuple[float, str, str, str]] = []
        """(monotonic time, tug id, phase, reason) at every change seen."""
        self.stamped_phases: list[tuple[float, str, str]] = []
        """(the status's own stamp: the tug's sim time, tug id, phase) at every change seen."""
        self.first_attached: dict[str, float] = {}
        """SITL sim time at which each tug was first seen attached in the ground truth."""
        self.max_incidents = 0

    def poll(self, seconds: float = 0.1) -> Any:
        from tugswarm.operator import collect

        before = {k: (v.phase, v.reason) for k, v in self.view.status.items()}
        collect(self.bus, self.config, seconds, self.view)
        now = time.monotonic()
        for tug_id, st in self.view.status.items():
            if before.get(tug_id) != (st.phase, st.reason):
                self.phases.append((now, tug_id, st.phase.name, st.reason))
                self.stamped_phases.append((st.t, tug_id, st.phase.name))
        truth = self.view.truth
        if truth is not None:
            self.max_incidents = max(self.max_incidents, truth.incidents)
            for g in truth.tugs:
                if g.attached and g.tug_id not in self.first_attached:
                    self.first_attached[g.tug_id] = truth.t
        return self.view

    def wait(self, predicate: Callable[[Any], bool], timeout_s: float, what: str) -> float:
        """Poll until ``predicate(view)``; returns the wall seconds it took."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            if predicate(self.poll(0.1)):
                return time.monotonic() - t0
        raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}; last statuses: "
                             + "; ".join(f"{k}: {v.phase.name} {v.reason!r}" for k, v in self.view.status.items()))

    def phase(self, tug_id: str) -> str | None:
        st = self.view.status.get(tug_id)
        return None if st is None else st.phase.name

    def close(self) -> None:
        self.bus.close()
