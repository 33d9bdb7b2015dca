"""The records that flow through `tugswarm.loop.pump` and into a mission log.

Inbound records are what a tug core's *inputs* are made of, exactly as the shell received them:
raw MAVLink bytes, raw zenoh payloads, and clock ticks, each with the time ``t`` [s] the shell
stamped. Outbound records are what one inbound record made the core and its codecs produce. The
mission log (`tugswarm.record.mcaplog`) stores both, one MCAP channel per record type, in the order
the pump produced them, so replay can feed the inbound records to a fresh core and compare the
outbound ones.

Rules:
1. Inbound payloads are raw bytes, never decoded values: replay must exercise the codecs too.
2. `CoreOut.canonical` is the canonical JSON text of the core's command
   (`tugswarm.record.canonical`); two commands are the same output exactly when these texts are
   equal. ``command`` is the live object when there is one (None when read back from a log).
3. Value types only; no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "MavlinkIn",
    "ZenohIn",
    "TickIn",
    "MavlinkOut",
    "ZenohOut",
    "CoreOut",
    "LogOut",
    "CoreError",
    "ShellOut",
    "Inbound",
    "Outbound",
    "LogRecord",
    "INBOUND_TYPES",
    "describe",
]


@dataclass(frozen=True, slots=True)
class MavlinkIn:
    """Bytes received from the autopilot link (any split: a datagram, a serial chunk)."""

    t: float
    """Receive time [s] (the core's clock: monotonic or sim seconds)."""
    data: bytes
    """The bytes exactly as received."""

    channel = "mavlink/rx"


@dataclass(frozen=True, slots=True)
class ZenohIn:
    """One zenoh sample received from the fleet."""

    t: float
    """Receive time [s]."""
    key: str
    """The sample's key expression (``tugswarm/<fleet>/tug/<id>/state``, ...)."""
    data: bytes
    """The raw payload bytes."""
    kind: str = "put"
    """zenoh's sample kind: ``put``, or ``delete`` (a liveliness token that vanished)."""

    channel = "zenoh/rx"

    def __post_init__(self) -> None:
        if self.kind not in ("put", "delete"):
            raise ValueError(f"kind: must be 'put' or 'delete', got {self.kind!r}")


@dataclass(frozen=True, slots=True)
class TickIn:
    """A clock tick: the periodic work of the core and of its MAVLink session runs at ``t``."""

    t: float
    """Tick time [s]."""

    channel = "tick"


@dataclass(frozen=True, slots=True)
class MavlinkOut:
    """One MAVLink frame to send to the autopilot."""

    t: float
    """Time [s] of the inbound record that caused it."""
    data: bytes

    channel = "mavlink/tx"


@dataclass(frozen=True, slots=True)
class ZenohOut:
    """One zenoh put to the fleet."""

    t: float
    key: str
    data: bytes

    channel = "zenoh/tx"


@dataclass(frozen=True, slots=True)
class CoreOut:
    """One domain-level output of the core (a command), serialised canonically."""

    t: float
    canonical: str
    """Canonical JSON of the command (`tugswarm.record.canonical.canonical_json`)."""
    command: Any = field(default=None, compare=False)
    """The live command object; None when the record was read back from a log."""

    channel = "core/out"


@dataclass(frozen=True, slots=True)
class LogOut:
    """A text record the core emitted (shown in Foxglove's Log panel)."""

    t: float
    level: str
    """``debug``, ``info``, ``warning``, ``error`` or ``fatal``."""
    text: str

    channel = "log"


@dataclass(frozen=True, slots=True)
class ShellOut:
    """MAVLink bytes the *shell* sent on its own, outside the pump (e.g. HOLD on SIGTERM).

    Logged so the mission log holds every byte sent; not a core output, so replay does not compare it.
    """

    t: float
    data: bytes

    channel = "shell/mavlink/tx"


@dataclass(frozen=True, slots=True)
class CoreError:
    """The core raised while handling the inbound record before this one (a bug; the shell stops)."""

    t: float
    error: str
    """``TypeName: message`` of the exception."""

    channel = "core/error"


Inbound = MavlinkIn | ZenohIn | TickIn
"""Everything a core's input is made of."""

Outbound = MavlinkOut | ZenohOut | CoreOut | LogOut
"""Everything one inbound record can produce."""

LogRecord = Inbound | Outbound | CoreError | ShellOut
"""Everything a mission log holds."""

INBOUND_TYPES = (MavlinkIn, ZenohIn, TickIn)


def _bytes_summary(data: bytes, limit: int = 24) -> str:
    head = data[:limit].hex(" ")
    return f"{len(data)} bytes: {head}{' ...' if len(data) > limit else ''}"


def describe(record: LogRecord) -> str:
    """A one-line human description of a record (for divergence reports)."""
    if isinstance(record, MavlinkIn | MavlinkOut | ShellOut):
        return f"{record.channel} t={record.t!r} {_bytes_summary(record.data)}"
    if isinstance(record, ZenohIn) and record.kind != "put":
        return f"{record.channel} t={record.t!r} {record.kind} key={record.key}"
    if isinstance(record, ZenohIn | ZenohOut):
        return f"{record.channel} t={record.t!r} key={record.key} {_bytes_summary(record.data)}"
    if isinstance(record, TickIn):
        return f"tick t={record.t!r}"
    if isinstance(record, CoreOut):
        return f"core/out t={record.t!r} {record.canonical}"
    if isinstance(record, LogOut):
        return f"log t={record.t!r} [{record.level}] {record.text}"
    return f"core/error t={record.t!r} {record.error}"
