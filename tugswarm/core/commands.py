"""The tug core's outbound vocabulary: everything `TugCore.handle` returns.

- Vehicle commands (`tugswarm.core.vehicle`: `SetMode`, `Arm`, `VelocitySetpoint`, ...): the shell
  hands them to `MavlinkSession.encode` unchanged.
- `Publish`: a zenoh put of our own `TugState` or `TugStatus`. The core names the *kind* of key,
  not the key: the shell knows the fleet name and builds ``tugswarm/<fleet>/tug/<id>/<kind>``.
- `LogRecord`: something a human reading the mission log should see (a phase transition and why,
  a human override, a gated jump). The core does not log; the shell writes these to the log.

Outputs are validated where they are built: a `VelocitySetpoint` cannot hold a NaN (vehicle.py),
and node.py checks every number before it builds one.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from tugswarm.core.messages import TugState, TugStatus
from tugswarm.core.vehicle import VehicleCommand

__all__ = ["PublishKind", "Publish", "LogRecord", "Command"]


class PublishKind(Enum):
    """The last part of our zenoh key: ``tugswarm/<fleet>/tug/<id>/<kind>``."""

    STATE = "state"
    STATUS = "status"


@dataclass(frozen=True, slots=True, kw_only=True)
class Publish:
    """Put ``message`` on our ``kind`` key."""

    kind: PublishKind
    message: TugState | TugStatus

    def __post_init__(self) -> None:
        expect = TugState if self.kind is PublishKind.STATE else TugStatus
        if not isinstance(self.message, expect):
            raise ValueError(f"message: a {self.kind.value} key carries {expect.__name__}, got {type(self.message).__name__}")


@dataclass(frozen=True, slots=True, kw_only=True)
class LogRecord:
    """A line for the mission log: ``kind`` is a short tag (``transition``, ``override``, ...)."""

    t: float
    kind: str
    text: str


Command = VehicleCommand | Publish | LogRecord
"""Everything `TugCore.handle` returns."""
