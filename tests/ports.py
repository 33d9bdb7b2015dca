"""Free loopback ports for tests that start real processes.

Ports come from below the kernel's ephemeral range (``ip_local_port_range``, 32768-60999 here): a port
picked by binding port 0 lies *inside* it, and between the pick and the child's bind any outgoing TCP
connection on the machine (every zenoh client is one) may be given that same port as its source port.
That race failed CI on a loaded machine (a daemon's zenoh listener: EADDRINUSE). Below the range only
another listener can take a port, and every port of a block is checked bindable first.
"""

from __future__ import annotations

import os
import random
import socket

__all__ = ["free_block", "free_port"]

_LOW, _HIGH = 20000, 32000
_rng = random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), "little"))  # parallel runs pick apart


def _bindable(kind: int, ports: list[int]) -> bool:
    socks = []
    try:
        for port in ports:
            s = socket.socket(socket.AF_INET, kind)
            socks.append(s)
            s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        for s in socks:
            s.close()


def free_block(kind: int, count: int, stride: int = 1) -> int:
    """A base port whose ``count`` ports ``base + stride * i`` are free now (``kind``: SOCK_STREAM or SOCK_DGRAM)."""
    for _ in range(500):
        base = _rng.randrange(_LOW, _HIGH - stride * count)
        if _bindable(kind, [base + stride * i for i in range(count)]):
            return base
    raise RuntimeError(f"no block of {count} free ports (stride {stride}) in {_LOW}-{_HIGH}")


def free_port(kind: int) -> int:
    """One free port."""
    return free_block(kind, 1)
