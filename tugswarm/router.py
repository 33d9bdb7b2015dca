"""``tugswarm router``: a router-mode zenoh session, the hub of a star topology.

The reference measured that a 50-tug all-to-all peer mesh saturates a 2-core machine while a star
through one router-mode session does not; a Python router session is a working router (no zenohd
on PyPI). It runs until SIGINT or SIGTERM and closes its session on the way out.

``python -m tugswarm.router --listen tcp/127.0.0.1:17447 [--connect tcp/other:17447] [--lease-ms 1000]``
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence

from tugswarm.transport.zenoh_bus import make_zenoh_config, open_session

__all__ = ["run_router", "main"]


def run_router(
    listen_endpoints: Sequence[str],
    connect_endpoints: Sequence[str] = (),
    lease_ms: int = 1000,
    *,
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
) -> None:
    """Run a router session on ``listen_endpoints`` until SIGINT/SIGTERM (or ``stop`` is set).

    Args:
        listen_endpoints: e.g. ``["tcp/127.0.0.1:17447"]``; multicast scouting stays off.
        connect_endpoints: other routers to link with (a star across machines).
        lease_ms: this router's session lease.
        stop: an event that ends the router (for in-process use); signals are only installed when
            running in the main thread.
        ready: set once the session is open.
    """
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, lambda *_: stop.set())
    session = open_session(make_zenoh_config("router", listen_endpoints, connect_endpoints, lease_ms))
    try:
        if ready is not None:
            ready.set()
        while not stop.wait(0.5):  # a timed wait, so signal handlers get to run promptly
            pass
    finally:
        session.close()


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry: ``--listen`` (repeatable, required), ``--connect`` (repeatable), ``--lease-ms``."""
    parser = argparse.ArgumentParser(prog="tugswarm router", description=__doc__.split("\n\n")[0])
    parser.add_argument("--listen", action="append", required=True, help="endpoint, e.g. tcp/127.0.0.1:17447")
    parser.add_argument("--connect", action="append", default=[], help="another router's endpoint")
    parser.add_argument("--lease-ms", type=int, default=1000)
    args = parser.parse_args(argv)
    try:
        run_router(args.listen, args.connect, args.lease_ms, ready=_Announce())
    except ValueError as err:
        print(f"tugswarm router: {err}", file=sys.stderr)
        return 2
    return 0


class _Announce(threading.Event):
    """Prints a READY line when the router is up (the launcher and tests wait for it)."""

    def set(self) -> None:
        print("READY", flush=True)
        super().set()


if __name__ == "__main__":
    sys.exit(main())
