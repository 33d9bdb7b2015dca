"""``tugswarm router``: a router-mode zenoh session, the hub of a star topology.

The reference measured that a 50-tug all-to-all peer mesh saturates a 2-core machine while a star
through one router-mode session does not; a Python router session is a working router (no zenohd
on PyPI). It runs until SIGINT or SIGTERM and closes its session on the way out.

``tugswarm router CONFIG`` listens on ``tcp/<zenoh.host>:<zenoh.base_port>`` with the config's lease
and links to the config's other ``zenoh.routers``; ``--listen``/``--connect``/``--lease-ms`` override
(``tugswarm router --listen tcp/127.0.0.1:17447`` needs no config at all).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence

import zenoh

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
    """Command-line entry: ``[CONFIG] [--listen EP]... [--connect EP]... [--lease-ms MS]``."""
    from tugswarm.cli import help_description
    parser = argparse.ArgumentParser(prog="tugswarm router", description=help_description(__doc__))
    parser.add_argument("config", nargs="?", help="fleet config (TOML); gives the endpoint and the lease")
    parser.add_argument("--listen", action="append", default=[], help="endpoint, e.g. tcp/127.0.0.1:17447")
    parser.add_argument("--connect", action="append", default=[], help="another router's endpoint")
    parser.add_argument("--lease-ms", type=int, default=None)
    args = parser.parse_args(argv)
    listen, connect, lease_ms = list(args.listen), list(args.connect), args.lease_ms
    try:
        if args.config:
            from tugswarm.config import load_config

            z = load_config(args.config).zenoh
            listen = listen or [f"tcp/{z.host}:{z.base_port}"]
            connect = connect or [ep for ep in z.routers if ep not in listen]
            lease_ms = z.lease_ms if lease_ms is None else lease_ms
        if not listen:
            parser.error("give a CONFIG or at least one --listen endpoint")
        run_router(listen, connect, 1000 if lease_ms is None else lease_ms, ready=_Announce())
    except (ValueError, OSError, zenoh.ZError) as err:  # ConfigError is a ValueError: it names file and key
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
