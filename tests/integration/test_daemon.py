"""``tugswarm tug``: the tick scheduler (pure), config errors, and one daemon against the real SITL.

The live tests run real processes on loopback (`tests.integration.fleet_procs`): the SITL with
``--zenoh`` and its sim clock, the barge bridge and one tug daemon; the test watches zenoh like an
operator and the autopilot like a ground station (pymavlink, sysid 255).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.integration.fleet_procs import ENV, ROOT, Fleet, Observer, write_config
from tugswarm.core.node import _due  # the core's own rate limiter: what the scheduler must satisfy
from tugswarm.shell import TickScheduler

P = 0.1


def simulate(arrivals: list[float], approach_from: float, *, hold_s: float = 0.003) -> tuple[list[float], list[float], TickScheduler]:
    """Drive a `TickScheduler` with position arrivals and the core's `_due`; (setpoint times, latencies)."""
    sched = TickScheduler(P, fallback_s=2.5 * P, hold_s=hold_s)
    next_due: float | None = None
    setpoints: list[float] = []
    latency: list[float] = []
    last_pos = None
    t, i = 0.0, 0
    while i < len(arrivals):
        tick = sched.next_tick()
        if tick <= arrivals[i]:
            t = max(tick, t)
            sched.ticked(t)
            approaching = t >= approach_from
            emitted = False
            if approaching:
                emitted, next_due = _due(t, next_due, P)
            sched.observed(t, approaching, emitted)
            if emitted:
                setpoints.append(t)
                latency.append(t - last_pos if last_pos is not None else float("nan"))
        else:
            t = last_pos = arrivals[i]
            sched.position(t)
            i += 1
    return setpoints, latency, sched


def test_outside_the_approach_every_position_ticks_at_once() -> None:
    s = TickScheduler(P, fallback_s=0.25)
    s.ticked(1.0)
    assert s.next_tick() == pytest.approx(1.25)  # fallback only
    s.position(1.05)
    assert s.next_tick() == 1.05
    s.ticked(1.05)
    assert s.next_tick() == pytest.approx(1.30)


@pytest.mark.parametrize("seed", range(4))
def test_in_phase_positions_each_make_a_setpoint_with_no_wait(seed: int) -> None:
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, P)
    arrivals = [phase + k * P + abs(rng.normal(0, 0.0007)) for k in range(300)]  # delivery jitter is late only
    sp, lat, sched = simulate(arrivals, approach_from=1.0 + rng.uniform(0, P))
    lat = np.array(lat[1:])
    assert len(sp) >= 285 and np.max(np.diff(sp)) < 1.2 * P
    assert np.percentile(lat, 99) <= 0.003 + 1e-9  # held at most hold_s, never a period
    assert sched.skipped == 0


def test_out_of_phase_start_costs_one_setpoint_then_every_position_is_due() -> None:
    # Positions stop for a while (a GPS dropout), the approach is entered on a fallback tick (every
    # 0.25 s: the last at 2.90 s makes the next setpoint due at 3.00 s), then positions resume 50 ms
    # before the due times: the first is skipped, the next is past its due time, and so on.
    arrivals = [k * P for k in range(10)] + [2.95 + k * P for k in range(100)]
    sp, lat, sched = simulate(arrivals, approach_from=2.0)
    after = [(t, dl) for t, dl in zip(sp, lat, strict=True) if t > 3.3]
    assert sched.skipped >= 1
    assert all(dl < 1e-9 for _, dl in after)  # ticked at the position itself
    assert len(after) >= 95 and max(np.diff([t for t, _ in after])) < 1.2 * P


def test_early_jitter_is_held_to_the_due_time_and_a_wrong_mirror_is_forgotten() -> None:
    s = TickScheduler(P, fallback_s=0.25, hold_s=0.003)
    s.ticked(1.0)
    s.observed(1.0, True, True)
    assert s.due == pytest.approx(1.1)
    s.position(1.098)  # 2 ms early: held
    assert s.next_tick() == pytest.approx(1.1)
    s.ticked(1.1)
    s.observed(1.1, True, False)  # the core did not emit although due by the mirror
    assert s.due is None
    s.position(1.15)
    assert s.next_tick() == 1.15


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(ValueError, match="hold < period < fallback"):
        TickScheduler(0.1, fallback_s=0.05)


# ------------------------------------------------------------------------- processes


def _run_cli(*args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tugswarm.cli", *args], cwd=ROOT, env=ENV, capture_output=True,
                          text=True, timeout=timeout_s)


@pytest.mark.integration
def test_a_bad_config_names_file_and_key_and_exits_2_before_touching_the_vehicle(tmp_path) -> None:
    good = write_config(tmp_path)
    text = good.read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("control_hz", "control_hz").replace("[controller]", "[controller]\nvmax_mps_typo = 1.0", 1))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as autopilot:  # listen where tug1's autopilot would be
        from tugswarm.config import load_config

        port = load_config(good).sitl.port(0)
        autopilot.bind(("127.0.0.1", port))
        autopilot.settimeout(0.5)
        r = _run_cli("tug", str(bad), "--id", "tug1", "--log-dir", str(tmp_path / "run"))
        assert r.returncode == 2
        assert f"{bad}: controller.vmax_mps_typo: unknown key" in r.stderr
        r2 = _run_cli("tug", str(good), "--id", "nope")
        assert r2.returncode == 2 and "no tug with id 'nope'" in r2.stderr
        addr = tmp_path / "addr.toml"
        addr.write_text(text.replace('id = "tug1"\n', 'id = "tug1"\nmavlink = "udpout:localhost"\n', 1))
        r3 = _run_cli("tug", str(addr), "--id", "tug1")
        assert r3.returncode == 2 and "tugs[0].mavlink" in r3.stderr
        with pytest.raises(socket.timeout):
            autopilot.recvfrom(1024)  # nothing was sent to the vehicle
    assert not (tmp_path / "run").exists()


def _gcs(port: int):
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    conn.mav.heartbeat_send(6, 8, 0, 0, 0)
    return conn


def _vehicle_mode(conn, sysid: int, timeout_s: float = 5.0) -> tuple[int, bool]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if msg is not None and msg.get_srcSystem() == sysid and msg.get_srcComponent() == 1:
            return int(msg.custom_mode), bool(msg.base_mode & 128)
    raise AssertionError("no vehicle heartbeat")


@pytest.mark.integration
def test_one_daemon_live_status_malformed_input_and_sigterm_hold(tmp_path) -> None:
    # Far from the barge, facing away: the approach lasts long enough to be interrupted.
    f = Fleet(write_config(tmp_path, tugs=[("tug1", 1, 4.5, 4.5, 45.0)]), tmp_path)
    obs = None
    gcs = None
    try:
        f.sitl(1.0)
        f.bridge()
        daemon = f.tug("tug1")
        obs = Observer(f.config)
        daemon.wait_for(r"^READY tug tug1 mavlink=udpout:127\.0\.0\.1:\d+ zenoh peer", 60)
        obs.wait(lambda v: obs.phase("tug1") == "WAITING" and v.status["tug1"].reason == "waiting for the start command",
                 60, "tug1 waiting for the start command (fix, heading and barge pose in)")
        st = obs.view.status["tug1"]
        assert st.version and st.health == 0

        # Malformed payloads on every key the daemon listens to: counted, the daemon carries on.
        fleet = obs.config.fleet.name
        garbage = {f"tugswarm/{fleet}/tug/tugX/state": b"\x01garbage",
                   f"tugswarm/{fleet}/tug/tug9/state": b"\x07" + bytes(70),  # wrong version
                   f"tugswarm/{fleet}/barge/pose": b"\x01" + bytes(10),  # truncated
                   f"tugswarm/{fleet}/cmd": b""}
        dropped0 = st.dropped
        for _ in range(3):
            for key, data in garbage.items():
                obs.bus.put(key, data)
            time.sleep(0.2)
        obs.wait(lambda v: v.status["tug1"].dropped >= dropped0 + 12, 10, "12 more drops counted")
        assert daemon.popen.poll() is None and obs.phase("tug1") == "WAITING"

        # Start: GUIDED + armed, approaching; then SIGTERM: HOLD confirmed, exit 0.
        assert f.fleet_cmd("start").returncode == 0
        obs.wait(lambda v: obs.phase("tug1") == "APPROACH", 20, "tug1 approaching")
        from tugswarm.config import load_config

        port = load_config(f.config).sitl.port(0)
        gcs = _gcs(port)
        deadline = time.monotonic() + 10
        while _vehicle_mode(gcs, 1) != (15, True):
            assert time.monotonic() < deadline, "never GUIDED and armed"
        daemon.signal(signal.SIGTERM)
        assert daemon.wait(15) == 0
        assert "SIGTERM: commanded HOLD (phase approach): the autopilot reports HOLD" in daemon.stderr()
        assert _vehicle_mode(gcs, 1)[0] == 4  # HOLD
        obs.wait(lambda v: v.alive.get("tug/tug1") is False, 5, "tug1's token gone")
    finally:
        if gcs is not None:
            gcs.close()
        if obs is not None:
            obs.close()
        f.close()
    logs = f.run_dir / "tugs" / "tug1"
    assert (logs / "mission.mcap").exists() and (logs / "telemetry.tlog").exists()
    r = _run_cli("replay", str(f.run_dir), timeout_s=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "tug1: identical" in r.stdout


@pytest.mark.integration
def test_a_restart_writes_the_next_mission_log_and_a_tug_dir_is_accepted_as_log_dir(tmp_path) -> None:
    f = Fleet(write_config(tmp_path, tugs=[("tug1", 1, 0.0, 2.6, -90.0)]), tmp_path)
    try:
        first = f.spawn("tug1-a", "-m", "tugswarm.cli", "tug", str(f.config), "--id", "tug1", "--log-dir",
                        str(f.run_dir / "tugs" / "tug1"))
        first.wait_for(r"^READY", 60)
        first.signal(signal.SIGINT)
        assert first.wait(15) == 0
        assert "SIGINT: no autopilot heartbeat ever: nothing to hold" in first.stderr()
        second = f.spawn("tug1-b", "-m", "tugswarm.cli", "tug", str(f.config), "--id", "tug1", "--log-dir", str(f.run_dir))
        second.wait_for(r"^READY", 60)
        second.signal(signal.SIGTERM)
        assert second.wait(15) == 0
    finally:
        f.close()
    names = sorted(p.name for p in (f.run_dir / "tugs" / "tug1").iterdir())
    assert names == ["mission-1.mcap", "mission.mcap", "telemetry-1.tlog", "telemetry.tlog"]


def _daemon_with_planted_core(f: Fleet, handle_body: str, clock: str = "monotonic") -> str:
    """A child script running tug1's real TugDaemon (pump, recorder, shell) with its core's ``handle``
    replaced by ``handle_body`` (the body of ``handle(event)``; it may call ``real_handle(event)``, read
    ``core`` and count in ``ticks[0]``): a real bug cannot be planted in the core from here."""
    return (
        "import sys\n"
        "from pathlib import Path\n"
        "from tugswarm import daemon, loop\n"
        "from tugswarm.config import load_config\n"
        "real = loop.build\n"
        "def build(cfg, tug_id):\n"
        "    core, codecs = real(cfg, tug_id)\n"
        "    real_handle, ticks = core.handle, [0]\n"
        "    def handle(event):\n"
        + "".join(f"    {line}\n" for line in handle_body.splitlines()) +
        "    core.handle = handle\n"
        "    return core, codecs\n"
        "loop.build = build\n"
        f"sys.exit(daemon.TugDaemon(load_config({str(f.config)!r}), 'tug1', log_dir=Path({str(f.run_dir)!r}),"
        f" clock={clock!r}).run())\n"
    )


@pytest.mark.integration
@pytest.mark.skipif(not hasattr(os, "getpgid"), reason="POSIX")
def test_a_core_exception_stops_setpoints_and_exits_1_with_the_input_logged(tmp_path) -> None:
    # The daemon's loop in a child whose core raises on its first tick (the same TugDaemon, pump and recorder).
    f = Fleet(write_config(tmp_path, tugs=[("tug1", 1, 0.0, 2.6, -90.0)]), tmp_path)
    code = _daemon_with_planted_core(f, (
        "    if type(event).__name__ == 'Tick':\n"
        "        raise ZeroDivisionError('planted')\n"
        "    return []\n"))
    try:
        p = f.spawn("crash", "-c", code)
        assert p.wait(60) == 1
        err = p.stderr()
        assert "core raised ZeroDivisionError: planted" in err and "on input: tick t=" in err
        assert "no more setpoints: not commanding HOLD" in err  # never commanded: not ours to stop
    finally:
        f.close()
    from tugswarm.record import CoreError, MissionLogReader

    records = list(MissionLogReader(f.run_dir / "tugs" / "tug1" / "mission.mcap").records())
    assert any(isinstance(r, CoreError) and "planted" in r.error for r in records)


@pytest.mark.integration
@pytest.mark.skipif(not hasattr(os, "getpgid"), reason="POSIX")
def test_a_core_exception_while_approaching_commands_hold_and_exits_1(tmp_path) -> None:
    # The vehicle is GUIDED and ours when the core breaks: the shell stops it (HOLD) instead of letting it
    # coast to the guided timeout. The core raises 20 ticks into the approach, after the real core has
    # commanded GUIDED and armed.
    f = Fleet(write_config(tmp_path, tugs=[("tug1", 1, 4.5, 4.5, 45.0)]), tmp_path)
    code = _daemon_with_planted_core(f, (
        "    out = real_handle(event)\n"
        "    if type(event).__name__ == 'Tick' and core.phase.name == 'APPROACH':\n"
        "        ticks[0] += 1\n"
        "        if ticks[0] > 20:\n"
        "            raise ZeroDivisionError('planted in the approach')\n"
        "    return out\n"), clock="sim")
    gcs = None
    try:
        f.sitl(1.0)
        f.bridge()
        p = f.spawn("crash", "-c", code)
        p.wait_for(r"^READY tug tug1", 60)
        from tugswarm.config import load_config

        obs = Observer(f.config)
        try:
            obs.wait(lambda v: obs.phase("tug1") == "WAITING" and v.status["tug1"].reason == "waiting for the start command",
                     60, "tug1 waiting for the start command")
        finally:
            obs.close()
        assert f.fleet_cmd("start").returncode == 0
        assert p.wait(60) == 1
        err = p.stderr()
        assert "core raised ZeroDivisionError: planted in the approach" in err
        assert "no more setpoints: commanded HOLD" in err
        gcs = _gcs(load_config(f.config).sitl.port(0))
        assert _vehicle_mode(gcs, 1)[0] == 4  # HOLD
    finally:
        if gcs is not None:
            gcs.close()
        f.close()


# ------------------------------------------------------------------------- SendFirst (the daemon's sink)


def _log_of(tmp_path, name: str, inputs: list, wrap: bool, fail_at: float) -> list:  # noqa: ANN001
    """Pump ``inputs`` through a real core and recorder (held by `SendFirst` or not); the log read back."""
    from tugswarm.config import config_to_table, load_config
    from tugswarm.daemon import SendFirst
    from tugswarm.loop import build, pump
    from tugswarm.record import MissionLogReader, MissionRecorder
    from tugswarm.record.mcaplog import LogHeader

    config = load_config(write_config(tmp_path))
    core, codecs = build(config, "tug1")

    class FailsAt:  # the real core, raising at one input as a core bug would
        def handle(self, event):  # noqa: ANN001, ANN202
            if event.t >= fail_at:
                raise RuntimeError("boom")
            return core.handle(event)

    header = LogHeader(tug_id="tug1", config=config_to_table(config), code_fingerprint="test")
    recorder = MissionRecorder(tmp_path / f"{name}.mcap", header)
    sink = SendFirst(recorder, limit=7) if wrap else recorder
    with pytest.raises(RuntimeError, match="boom"):
        try:
            for k, _step in enumerate(pump(FailsAt(), codecs, iter(inputs), sink=sink)):
                if wrap and k % 3 == 2:
                    sink.flush()  # as the daemon does when its loop goes idle
        finally:
            if wrap:
                sink.flush()
            recorder.close()
    return [(type(r).__name__, r.t, getattr(r, "canonical", None)) for r in MissionLogReader(tmp_path / f"{name}.mcap").records()]


def test_send_first_writes_the_same_log_in_the_same_order_and_the_failing_input_before_the_error(tmp_path) -> None:
    from tugswarm.record import TickIn

    inputs = [TickIn(0.1 * k) for k in range(1, 40)]
    direct = _log_of(tmp_path, "direct", inputs, wrap=False, fail_at=3.5)
    held = _log_of(tmp_path, "held", inputs, wrap=True, fail_at=3.5)
    assert held == direct
    assert [name for name, _t, _c in held[-2:]] == ["TickIn", "CoreError"] and held[-2][1] >= 3.5
    assert sum(name == "TickIn" for name, _t, _c in held) == 35 and any(name == "CoreOut" for name, _t, _c in held)
