"""The tug core's inbound vocabulary: everything `TugCore.handle` accepts. Every event carries ``t``.

``t`` is always the *receive* time on this tug's clock (monotonic seconds, or sim seconds under a
sim clock), stamped by the shell. The core never reads a clock: `Tick` is how time passes, and the
only event on which the core predicts, checks staleness, runs the state machine and commands.

- Vehicle events (`tugswarm.core.vehicle`): decoded MAVLink from our autopilot. They already carry
  their receive ``t``, so they are events as they are.
- `Received`: a zenoh payload decoded by `tugswarm.codec.payloads`. Its message has its own ``t``
  (the publisher's fleet time); the wrapper adds ours. The shell passes the key's id part so the
  core can refuse a payload whose key and body disagree.
- `Liveliness`: a peer's liveliness token appeared or vanished (a vanished neighbour is stale at once).
- `InputDropped`: the shell could not decode something (a `DecodeError`, a MAVLink CRC error, a
  frame from another system id). The core only counts it, so the counters in the status (and in
  replay) come from one place.

Don't subclass these (h11's rule): dispatch is by exact type.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tugswarm.core.messages import BargePose, FleetCommand, SimClock, TugState
from tugswarm.core.vehicle import VehicleEvent

__all__ = ["Tick", "Received", "Liveliness", "InputDropped", "BusMessage", "Event"]

BusMessage = TugState | BargePose | FleetCommand | SimClock
"""What a tug core subscribes to on zenoh."""


def _t(t: float) -> None:
    if not (isinstance(t, (int, float)) and math.isfinite(t)):
        raise ValueError(f"t: must be a finite time in seconds, got {t!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class Tick:
    """Time has passed: predict, check staleness, run the state machine, command (at the configured rates)."""

    t: float

    def __post_init__(self) -> None:
        _t(self.t)


@dataclass(frozen=True, slots=True, kw_only=True)
class Received:
    """A decoded zenoh payload, received at ``t``."""

    t: float
    message: BusMessage
    key_id: str = ""
    """The tug id in the key (``tug/<id>/state``); ``""`` for keys without one."""

    def __post_init__(self) -> None:
        _t(self.t)
        if not isinstance(self.message, (TugState, BargePose, FleetCommand, SimClock)):
            raise ValueError(f"message: not a tug-core bus message: {type(self.message).__name__}")


@dataclass(frozen=True, slots=True, kw_only=True)
class Liveliness:
    """A liveliness token ``tugswarm/<fleet>/alive/<role>/<id>`` appeared (alive) or vanished."""

    t: float
    role: str
    peer_id: str
    alive: bool

    def __post_init__(self) -> None:
        _t(self.t)


@dataclass(frozen=True, slots=True, kw_only=True)
class InputDropped:
    """Something the shell received could not be decoded; ``channel`` is ``"mavlink"`` or ``"zenoh"``."""

    t: float
    channel: str
    reason: str
    """A short machine-friendly reason (a `DecodeError.reason`), a counter key."""

    def __post_init__(self) -> None:
        _t(self.t)


Event = Tick | Received | Liveliness | InputDropped | VehicleEvent
"""Everything `TugCore.handle` accepts."""
