"""The MAVLink byte pipe: UDP, TCP or serial from one address string. Raw bytes only.

This layer moves bytes and stamps them with a clock; it does not parse MAVLink. The daemon feeds
what `MavlinkLink.recv` returns into a `tugswarm.codec.mavlink.MavlinkSession`, so replay can feed
the same session from a log. Plain sockets for UDP/TCP; pyserial (already present as a pymavlink/
MAVProxy dependency) for serial ports, imported only when a serial address is opened.

Address forms (mavutil's, so configs read the same as MAVProxy command lines):

| address | meaning |
| --- | --- |
| ``udpout:HOST:PORT`` | send to HOST:PORT (the SITL endpoints, mavlink-router servers); read its replies |
| ``udpin:HOST:PORT`` / ``udp:HOST:PORT`` | bind HOST:PORT, reply to whoever sent last (ArduPilot ``udpclient``) |
| ``tcp:HOST:PORT`` | connect to a TCP server (SITL SERIAL0 ``tcp:5760``); reconnects every second |
| ``serial:DEV:BAUD``, ``DEV:BAUD``, ``DEV`` | a serial port (``/dev/ttyUSB0:57600``; default 57600 baud) |
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")  # for any mavutil user in this process (reference §4.2)

import errno  # noqa: E402
import select  # noqa: E402
import socket  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from typing import Any, Literal  # noqa: E402

from tugswarm.transport.clock import Clock, MonotonicClock  # noqa: E402

__all__ = ["LinkAddress", "parse_address", "MavlinkLink"]

_MAX_DATAGRAM = 65535
_RETRY_S = 1.0


@dataclass(frozen=True, slots=True)
class LinkAddress:
    """A parsed link address. ``host``/``port`` for network kinds, ``device``/``baud`` for serial."""

    kind: Literal["udpout", "udpin", "tcp", "serial"]
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0


def parse_address(address: str) -> LinkAddress:
    """Parse a link address (see the module table).

    Raises:
        ValueError: naming the address and what is wrong with it.
    """
    def host_port(rest: str) -> tuple[str, int]:
        host, sep, port = rest.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"address {address!r}: want HOST:PORT with a port in 1..65535")
        return host, int(port)

    scheme, sep, rest = address.partition(":")
    if sep and scheme in ("udpout", "udpin", "udp", "tcp"):
        host, port = host_port(rest)
        return LinkAddress(kind="udpin" if scheme == "udp" else scheme, host=host, port=port)  # type: ignore[arg-type]
    device = rest if sep and scheme == "serial" else address
    if not (device.startswith("/dev/") or device.upper().startswith("COM")):
        raise ValueError(f"address {address!r}: not udpout:/udpin:/udp:/tcp:HOST:PORT or a serial device")
    dev, sep, baud = device.rpartition(":")
    if sep and baud.isdigit():
        return LinkAddress(kind="serial", device=dev, baud=int(baud))
    return LinkAddress(kind="serial", device=device, baud=57600)


class MavlinkLink:
    """A nonblocking MAVLink byte link.

    Args:
        address: a link address string or `LinkAddress`.
        clock: stamps received chunks (default `MonotonicClock`).

    Attributes:
        counters: ``rx_bytes``, ``rx_chunks``, ``tx_bytes``, ``tx_errors``, ``no_peer`` (udpin sends
            before anyone spoke), ``reconnects``.
        peer: where UDP sends go (udpout: fixed; udpin: the last sender), or None.
    """

    def __init__(self, address: str | LinkAddress, clock: Clock | None = None) -> None:
        self.address = parse_address(address) if isinstance(address, str) else address
        self.clock: Clock = clock or MonotonicClock()
        self.counters = dict.fromkeys(("rx_bytes", "rx_chunks", "tx_bytes", "tx_errors", "no_peer", "reconnects"), 0)
        self.peer: tuple[str, int] | None = None
        self._sock: socket.socket | None = None
        self._serial: Any = None
        self._connected = False
        self._retry_at = 0.0
        self._closed = False
        self._open()

    # ------------------------------------------------------------ open / close

    def _open(self) -> None:
        a = self.address
        if a.kind == "udpout":
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.setblocking(False)
            self.peer = (socket.gethostbyname(a.host), a.port)
            self._connected = True
        elif a.kind == "udpin":
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._sock.bind((a.host, a.port))
            self._sock.setblocking(False)
            self._connected = True
        elif a.kind == "tcp":
            self._tcp_connect()
        else:
            self._serial_open()

    def _tcp_connect(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock.setblocking(False)
        self._connected = False
        err = self._sock.connect_ex((self.address.host, self.address.port))
        if err == 0:
            self._connected = True
        elif err != errno.EINPROGRESS:  # refused at once (loopback)
            self._schedule_retry()

    def _serial_open(self) -> None:
        try:
            import serial  # pyserial
        except ImportError as err:  # pragma: no cover - pyserial ships with MAVProxy/pymavlink setups
            raise RuntimeError(f"address {self.address.device!r}: serial links need pyserial") from err
        try:
            self._serial = serial.Serial(self.address.device, self.address.baud, timeout=0, write_timeout=0)
            self._connected = True
        except (OSError, serial.SerialException):
            self._serial = None
            self._schedule_retry()

    def _schedule_retry(self) -> None:
        self._connected = False
        self._retry_at = time.monotonic() + _RETRY_S
        if self.address.kind == "tcp" and self._sock is not None:
            self._sock.close()  # a TCP socket is never reused; _tcp_connect makes a new one
            self._sock = None

    def _maybe_reconnect(self) -> None:
        if self._connected or self._closed or time.monotonic() < self._retry_at:
            return
        self.counters["reconnects"] += 1
        if self.address.kind == "tcp":
            self._tcp_connect()
        elif self.address.kind == "serial":
            self._serial_open()

    def close(self) -> None:
        """Close the socket or port (idempotent)."""
        self._closed = True
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        if self._serial is not None:
            self._serial.close()
            self._serial = None

    def __enter__(self) -> MavlinkLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ I/O

    @property
    def connected(self) -> bool:
        """True when bytes can flow (UDP: always; TCP: connected; serial: port open)."""
        if self.address.kind == "tcp" and not self._connected and self._sock is not None:
            self._check_tcp_connected()
        return self._connected

    def _check_tcp_connected(self) -> None:
        assert self._sock is not None
        _r, w, _x = select.select([], [self._sock], [], 0)
        if w:
            err = self._sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            if err == 0:
                self._connected = True
            else:
                self._schedule_retry()

    def fileno(self) -> int:
        """The descriptor to wait on (-1 while a TCP or serial link is down)."""
        if self._serial is not None:
            return int(self._serial.fileno())
        if self._sock is not None and (self._connected or self.address.kind != "tcp"):
            return self._sock.fileno()
        return -1

    def wait(self, timeout_s: float) -> bool:
        """Block at most ``timeout_s`` until bytes may be readable; True if they may be."""
        self._maybe_reconnect()
        fd = self.fileno()
        if fd < 0:
            time.sleep(max(0.0, min(timeout_s, _RETRY_S)))
            return False
        readable, _w, _x = select.select([fd], [], [], max(0.0, timeout_s))
        return bool(readable)

    def recv(self, max_chunks: int = 256) -> list[tuple[float, bytes]]:
        """Everything readable now, without blocking, as ``(t_recv, bytes)`` chunks.

        UDP gives one chunk per datagram; TCP and serial give whatever the kernel buffered (frames
        may be split across chunks: the session reassembles them).
        """
        self._maybe_reconnect()
        out: list[tuple[float, bytes]] = []
        for _ in range(max_chunks):
            data = self._read_one()
            if not data:
                break
            out.append((self.clock.now(), data))
            self.counters["rx_bytes"] += len(data)
            self.counters["rx_chunks"] += 1
        return out

    def _read_one(self) -> bytes | None:
        kind = self.address.kind
        try:
            if kind in ("udpout", "udpin"):
                assert self._sock is not None
                data, sender = self._sock.recvfrom(_MAX_DATAGRAM)
                if kind == "udpin":
                    self.peer = sender  # reply to whoever spoke last, like mavutil udpin
                return data
            if kind == "tcp":
                if self._sock is None or not self.connected:
                    return None
                data = self._sock.recv(_MAX_DATAGRAM)
                if not data:  # orderly close by the server
                    self._schedule_retry()
                return data
            if self._serial is None:
                return None
            waiting = self._serial.in_waiting
            return self._serial.read(waiting) if waiting else None
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:  # ECONNRESET/ECONNREFUSED on sockets, a vanished USB device on serial
            if kind in ("tcp", "serial"):
                if self._serial is not None:
                    self._serial.close()
                    self._serial = None
                self._schedule_retry()
            return None

    def send(self, data: bytes) -> bool:
        """Send one chunk (one MAVLink frame, usually). False if it could not go out now (counted)."""
        kind = self.address.kind
        try:
            if kind in ("udpout", "udpin"):
                if self.peer is None:
                    self.counters["no_peer"] += 1
                    return False
                assert self._sock is not None
                self._sock.sendto(data, self.peer)
            elif kind == "tcp":
                if self._sock is None or not self.connected:
                    self._maybe_reconnect()
                    self.counters["tx_errors"] += 1
                    return False
                self._sock.sendall(data)  # nonblocking: a full buffer raises, the frame is dropped
            else:
                if self._serial is None:
                    self._maybe_reconnect()
                    self.counters["tx_errors"] += 1
                    return False
                self._serial.write(data)
        except (OSError, ValueError) as err:  # ValueError: pyserial's write timeout/closed port
            self.counters["tx_errors"] += 1
            if kind in ("tcp", "serial") and not isinstance(err, BlockingIOError):
                self._schedule_retry()
            return False
        self.counters["tx_bytes"] += len(data)
        return True
