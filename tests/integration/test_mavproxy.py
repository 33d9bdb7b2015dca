"""MAVProxy (third-party, from PyPI) drives a SITL tug the way ArduPilot's autotest drives MAVProxy.

pexpect spawns ``mavproxy.py --master udpout:127.0.0.1:PORT`` interactively (reference §5: ``--cmd``
would run before the first HEARTBEAT), waits for "online system 1", skips MAVLink-FTP with
``set param_ftp false``, switches to GUIDED, arms, sends ``velocity`` commands, and sees the tug move
through a second, independent pymavlink client on the same endpoint. Then it stops and sees Rover's
3 s timeout text. The session transcript is kept (``python tests/integration/test_mavproxy.py OUT``
writes it to OUT; docs/sitl-mavproxy-session.txt was made that way).
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import pexpect  # noqa: E402  (a test dependency in pyproject's [test] extra)
import pymap3d  # noqa: E402
import pytest  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from tests.ports import free_block  # noqa: E402

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
MODULES = "misc,wp,rally,fence,param,arm,mode,rc,cmdlong,output"  # ArduPilot autotest's list


def _enu(msg) -> tuple[float, float]:
    x, y, _ = pymap3d.geodetic2enu(msg.lat * 1e-7, msg.lon * 1e-7, 0.0, 38.98290, -76.48410, 0.0)
    return float(x), float(y)


def run_session(workdir: Path, transcript: Path) -> dict[str, object]:
    """Start the SITL and MAVProxy, run the scripted session, return what was observed."""
    base = free_block(socket.SOCK_DGRAM, 4, 10)
    config = workdir / "demo.toml"
    text = re.sub(r"\[sitl\][^\[]*", f"[sitl]\nbase_port = {base}\nport_stride = 10\n\n",
                  (ROOT / "configs" / "demo.toml").read_text())
    config.write_text(text)
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", str(config)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    observed: dict[str, object] = {}
    child = None
    watcher = None
    try:
        assert "tugswarm SITL" in sitl.stdout.readline()
        watcher = mavutil.mavlink_connection(f"udpout:127.0.0.1:{base}", source_system=254, source_component=190)
        watcher.mav.heartbeat_send(6, 8, 0, 0, 0)
        mavproxy = shutil.which("mavproxy.py") or str(Path(sys.executable).with_name("mavproxy.py"))
        child = pexpect.spawn(sys.executable, [mavproxy, "--master", f"udpout:127.0.0.1:{base}", "--no-state",
                                               "--default-modules", MODULES],
                              cwd=str(workdir), encoding="utf-8", timeout=30, env={**os.environ, "HOME": str(workdir)})
        child.logfile_read = transcript.open("w")
        child.expect("online system 1")
        child.sendline("set param_ftp false")
        child.expect(r"Received (\d+) parameters", timeout=40)
        observed["parameters"] = int(child.match.group(1))
        child.sendline("mode GUIDED")
        child.expect("Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
        child.expect("GUIDED>")
        child.sendline("arm throttle")
        child.expect("Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
        child.expect("Throttle armed")
        # the watcher's socket has queued every message since it connected, the first ones sent before the
        # navigation was up (lat = lon = 0, as ArduPilot sends them): drain it, then take a fresh position
        while watcher.recv_match(blocking=False) is not None:
            pass
        start = _enu(watcher.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=5))
        for _ in range(7):  # tug1 faces south: 0.2 m/s ahead in BODY_NED (mask 4039), resent every second
            child.sendline("velocity 0.2 0 0")
            # MAVProxy echoes the vector; its prompt is redrawn around asynchronous output and was seen
            # split ("G" ... "UIDED> ") in a CI run, so the echo is what marks the command as taken
            child.expect(r"z:-?\d+\.\d+")
            time.sleep(1.0)
            watcher.mav.heartbeat_send(6, 8, 0, 0, 0)
        child.sendline("status GLOBAL_POSITION_INT")
        child.expect(r"GLOBAL_POSITION_INT \{[^}]*\}")
        while watcher.recv_match(blocking=False) is not None:
            pass
        moved = _enu(watcher.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=5))
        observed["start"], observed["moved"] = start, moved
        child.expect("target not received last 3secs, stopping", timeout=10)
        observed["timeout_text"] = True
        child.sendline("disarm")
        child.expect("Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
        child.expect("Throttle disarmed")
        child.sendline("mode HOLD")
        child.expect("HOLD>")
    finally:
        # Each clean-up step runs whatever the one before it raised: a MAVProxy that will not die
        # (pexpect's "Could not terminate the child" on a loaded machine) must not leave the SITL running.
        try:
            if child is not None:
                child.sendline("exit")
                try:
                    child.close(force=True)
                except pexpect.ExceptionPexpect:
                    os.kill(child.pid, signal.SIGKILL)
                child.logfile_read.close()
            if watcher is not None:
                watcher.close()
        finally:
            sitl.send_signal(signal.SIGTERM)
            try:
                out, _ = sitl.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                sitl.kill()
                out, _ = sitl.communicate(timeout=10)
            observed["sitl_exit"] = sitl.returncode
            observed["sitl_out"] = out
    return observed


def test_mavproxy_connects_switches_to_guided_arms_and_the_tug_moves(tmp_path) -> None:
    transcript = tmp_path / "mavproxy-session.txt"
    seen = run_session(tmp_path, transcript)
    assert seen["parameters"] > 50
    (x0, y0), (x1, y1) = seen["start"], seen["moved"]
    assert y0 - y1 > 0.6 and abs(x1 - x0) < 0.3  # south, the way the bow pointed
    assert seen["timeout_text"]
    assert seen["sitl_exit"] == 0
    text = transcript.read_text()
    assert "Detected vehicle 1:1" in text and "Mode GUIDED" in text


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "mavproxy-session.txt").resolve()
    work = out.parent / ".mavproxy-work"
    work.mkdir(exist_ok=True)
    result = run_session(work, out)
    shutil.rmtree(work, ignore_errors=True)
    header = (f"# MAVProxy {MODULES!r} modules against `python -m sitl configs/demo.toml` (tug1, sysid 1), recorded by\n"
              f"# `python tests/integration/test_mavproxy.py {out.name}`; a second pymavlink client watched the tug move\n"
              f"# from {tuple(round(v, 2) for v in result['start'])} to {tuple(round(v, 2) for v in result['moved'])} "
              "(world ENU, m) while the velocity commands ran.\n\n")
    out.write_text(header + out.read_text().replace("\r\n", "\n").replace("\r", ""))
    print({k: v for k, v in result.items() if k != "sitl_out"})
    print(math.dist(result["start"], result["moved"]), "m moved")
