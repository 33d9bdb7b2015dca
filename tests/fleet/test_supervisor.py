"""The supervisor on tiny real children (python -c): prefixed output, restart policy, SIGTERM -> SIGKILL, ports."""

from __future__ import annotations

import io
import os
import socket
import sys
import time

import pytest

from tugswarm.fleet.plan import Port, ProcessSpec
from tugswarm.fleet.supervisor import Supervisor, busy_ports, port_free, wait_ports_free


def _spec(name: str, code: str, restartable: bool = True) -> ProcessSpec:
    return ProcessSpec(name, "tug", (sys.executable, "-c", code), (("PYTHONUNBUFFERED", "1"),), (), restartable)


def _wait(cond, timeout_s: float = 10.0) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def test_output_is_prefixed_line_by_line_and_a_clean_exit_is_not_restarted() -> None:
    out = io.StringIO()
    sup = Supervisor([_spec("a", "print('one'); print('two')"), _spec("bb", "import sys; print('x', file=sys.stderr)")],
                     out=out)
    sup.start()
    events = []
    _wait(lambda: events.extend(sup.poll()) or all(c.done for c in sup.children))
    sup.stop([["a", "bb"]])
    lines = out.getvalue().splitlines()
    assert "[a ] one" in lines and "[a ] two" in lines and "[bb] x" in lines
    assert sorted((e.name, e.kind, e.status) for e in events) == [("a", "exited", 0), ("bb", "exited", 0)]


def test_a_crashing_child_is_restarted_up_to_the_limit_then_given_up() -> None:
    out = io.StringIO()
    code = "import os, sys; print('run', os.environ.get('TUGSWARM_RESTART', '0')); sys.exit(1)"
    sup = Supervisor([_spec("t", code)], restart="on-failure", max_restarts=2, out=out)
    sup.start()
    events = []
    _wait(lambda: events.extend(sup.poll()) or sup.child("t").done)
    assert [e.kind for e in events] == ["exited", "restarted", "exited", "restarted", "exited", "gave-up"]
    assert sup.child("t").restarts == 2 and sup.child("t").statuses == [1, 1, 1]
    sup.stop([["t"]])
    assert [ln for ln in out.getvalue().splitlines() if "run" in ln] == ["[t] run 0", "[t] run 1", "[t] run 2"]


def test_usage_errors_and_the_never_policy_and_the_sitl_are_not_restarted() -> None:
    for spec, policy in ((_spec("u", "import sys; sys.exit(2)"), "on-failure"),
                         (_spec("n", "import sys; sys.exit(1)"), "never"),
                         (_spec("s", "import sys; sys.exit(1)", restartable=False), "on-failure")):
        sup = Supervisor([spec], restart=policy, out=io.StringIO())
        sup.start()
        events = []
        _wait(lambda: events.extend(sup.poll()) or sup.children[0].done)  # noqa: B023
        assert [e.kind for e in events] == ["exited"], (spec.name, events)
        sup.stop([[spec.name]])


def test_stop_terminates_in_order_and_kills_what_ignores_sigterm_with_its_grandchildren(tmp_path) -> None:  # noqa: ANN001
    order = tmp_path / "order"
    polite = f"import signal, sys, time\ndef h(*a):\n    open({str(order)!r}, 'a').write('%s\\n' % sys.argv[1]); sys.exit(0)\n" \
             "signal.signal(signal.SIGTERM, h)\nprint('up', flush=True)\nwhile True: time.sleep(0.05)"
    stubborn = ("import signal, subprocess, sys, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
                "p = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)']); "
                "print('grandchild', p.pid, flush=True); time.sleep(60)")
    specs = [ProcessSpec(n, "tug", (sys.executable, "-c", polite, n), (), (), True) for n in ("late", "early")]
    specs.append(_spec("mule", stubborn))
    out = io.StringIO()
    sup = Supervisor(specs, out=out)
    sup.start()
    _wait(lambda: out.getvalue().count("up") == 2 and "grandchild" in out.getvalue())
    grandchild = int(out.getvalue().split("grandchild ")[1].split()[0])
    pids = sup.pids()
    killed = sup.stop([["early"], ["late", "mule"]], term_s=1.0)
    assert order.read_text().split() == ["early", "late"]
    assert len(killed) == 1 and killed[0].startswith("mule") and "SIGKILL" in killed[0]
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    _wait(lambda: not _exists(grandchild), 5.0)  # the SIGKILL went to the whole process group
    assert sup.alive_names() == []


def _exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie (reparented, not yet reaped) counts as gone
        return f.read().split(")")[-1].split()[0] != "Z"


def test_port_checks(free_tcp_port, free_udp_port) -> None:  # noqa: ANN001
    tcp, udp = Port("tcp", "127.0.0.1", free_tcp_port()), Port("udp", "127.0.0.1", free_udp_port())
    assert port_free(tcp) and port_free(udp)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as u:
        s.bind(("127.0.0.1", tcp.port))
        s.listen()
        u.bind(("127.0.0.1", udp.port))
        assert busy_ports([tcp, udp]) == [tcp, udp]
        assert wait_ports_free([tcp], timeout_s=0.2) == [tcp]
    assert wait_ports_free([tcp, udp], timeout_s=2.0) == []
