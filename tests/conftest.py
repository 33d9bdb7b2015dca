"""Shared test fixtures. Keep it small; add yours with a focused str_replace.

MAVLINK20/MAVLINK_DIALECT are set here, before any test module imports ``pymavlink.mavutil``, so
every ``mavutil`` connection in the tests speaks MAVLink 2 with the ardupilotmega dialect.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

import socket  # noqa: E402
from collections.abc import Callable  # noqa: E402

import pytest  # noqa: E402

from tests.ports import free_port  # noqa: E402  (below the ephemeral range: see tests/ports.py)


@pytest.fixture
def free_tcp_port() -> Callable[[], int]:
    """A function returning a currently free TCP port on 127.0.0.1 (call it once per port needed)."""
    return lambda: free_port(socket.SOCK_STREAM)


@pytest.fixture
def free_udp_port() -> Callable[[], int]:
    """A function returning a currently free UDP port on 127.0.0.1."""
    return lambda: free_port(socket.SOCK_DGRAM)


@pytest.fixture
def zenoh_endpoint(free_tcp_port: Callable[[], int]) -> Callable[[], str]:
    """A function returning a fresh ``tcp/127.0.0.1:<free port>`` zenoh endpoint per call."""
    return lambda: f"tcp/127.0.0.1:{free_tcp_port()}"
