"""The ONE loop between a tug's inputs and its core, shared by the live daemon and by replay.

``pump(core, codecs, inbound, sink=None)`` takes inbound records (raw MAVLink bytes, raw zenoh
samples, ticks, each with its time ``t``), decodes each through the codecs, feeds the resulting
events to the core, and encodes what the core returns. The live daemon's ``inbound`` iterator merges
its transport queues and its clock; replay's is the mission-log reader. Same function, same codecs,
same core: that is what makes replay honest (style-anchors §5, house rule 11).

Determinism: everything that can influence the core passes through ``inbound`` (ticks and time
stamps included), the codecs are created fresh from the config (`build`), and nothing here reads a
clock or a random source. The outputs of a step are a function of the config and of the records so
far, so replay reproduces them exactly (`tugswarm.record.canonical` defines "exactly").

Recording: pass the daemon's `tugswarm.record.recorder.MissionRecorder` as ``sink``: it sees each
inbound record *before* the core does (a record that crashes the core is in the log), the step's
outputs after, and the exception if the core raised.

`TugCodecs` is the codec pair of one tug daemon: its `tugswarm.codec.mavlink.MavlinkSession` and the
zenoh payload codec with the fleet's key space. Decoding problems become `InputDropped` events, so
the core's counters (and therefore its status payloads) are replayed too.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from tugswarm.codec import payloads
from tugswarm.codec.errors import DecodeError
from tugswarm.codec.mavlink import DROP_KEYS, MavlinkSession
from tugswarm.core.commands import LogRecord, Publish, PublishKind
from tugswarm.core.events import InputDropped, Liveliness, Received, Tick
from tugswarm.core.vehicle import VehicleCommand
from tugswarm.record.canonical import canonical_json
from tugswarm.record.records import CoreOut, Inbound, LogOut, MavlinkIn, MavlinkOut, Outbound, TickIn, ZenohIn, ZenohOut

__all__ = ["Step", "Core", "Codecs", "Sink", "TugCodecs", "pump", "build", "LOG_LEVEL_OF_KIND"]

_VEHICLE_COMMANDS = VehicleCommand.__args__  # type: ignore[attr-defined]

LOG_LEVEL_OF_KIND: dict[str, str] = {
    "transition": "info",
    "neighbour": "warning",
    "override": "warning",
    "fault": "error",
}
"""`LogRecord.kind` -> the level shown in Foxglove's Log panel (anything else: ``info``)."""


@dataclass(frozen=True, slots=True)
class Step:
    """What one inbound record did."""

    input: Inbound
    events: tuple[Any, ...]
    """The core events the codecs decoded from ``input`` (in the order the core saw them)."""
    outputs: tuple[Outbound, ...]
    """Everything produced, in order: the codecs' own bytes (our heartbeat, stream requests), then
    for each command of the core its `CoreOut` followed by its encoded `MavlinkOut` / `ZenohOut` /
    `LogOut`."""

    @property
    def to_send(self) -> tuple[MavlinkOut | ZenohOut, ...]:
        """The outputs a daemon puts on the wire (MAVLink frames and zenoh puts), in order."""
        return tuple(o for o in self.outputs if isinstance(o, MavlinkOut | ZenohOut))


class Core(Protocol):
    def handle(self, event: Any) -> list[Any]: ...


class Codecs(Protocol):
    def inbound(self, record: Inbound) -> tuple[Sequence[Any], Sequence[Outbound]]:
        """Decode one record: the core events, and any bytes the codecs themselves send now."""
        ...

    def outbound(self, command: Any, t: float) -> Sequence[Outbound]:
        """Encode one core command produced at ``t``."""
        ...


class Sink(Protocol):
    def input(self, record: Inbound) -> None: ...
    def outputs(self, step: Step) -> None: ...
    def error(self, record: Inbound, exc: BaseException) -> None: ...


def pump(core: Core, codecs: Codecs, inbound: Iterable[Inbound], *, sink: Sink | None = None) -> Iterator[Step]:
    """Decode each inbound record, feed its events to the core, encode the core's commands.

    Args:
        core: a `tugswarm.core.node.TugCore` (anything with ``handle(event) -> list``).
        codecs: a `TugCodecs` built for the same config and tug.
        inbound: the records, in the order the core must see them.
        sink: called with each record before it is handled, each step after, and the exception
            if handling raised (a `MissionRecorder` in the daemon; None in replay).

    Yields:
        One `Step` per inbound record, lazily (the next record is read only when asked for).

    Raises:
        Whatever the core or a codec raised (a bug, house rule 8): after ``sink.error``.
    """
    for record in inbound:
        if sink is not None:
            sink.input(record)
        try:
            events, own = codecs.inbound(record)
            outputs: list[Outbound] = list(own)
            for event in events:
                for command in core.handle(event):
                    outputs.append(CoreOut(record.t, canonical_json(command), command))
                    outputs.extend(codecs.outbound(command, record.t))
        except Exception as exc:
            if sink is not None:
                sink.error(record, exc)
            raise
        step = Step(record, tuple(events), tuple(outputs))
        if sink is not None:
            sink.outputs(step)
        yield step


class TugCodecs:
    """The codecs of one tug daemon (see the module doc). Stateful: one instance per run.

    Args:
        config: the resolved `tugswarm.config.FleetConfig`.
        tug_id: which tug.
    """

    def __init__(self, config: Any, tug_id: str) -> None:
        tug = config.tug(tug_id)
        self.tug_id = tug_id
        self.fleet = config.fleet.name
        self.mavlink = MavlinkSession(vehicle_sysid=tug.sysid, link_timeout_s=config.timeouts.link_s)
        self._bus_kinds = {
            payloads.barge_pose_key(self.fleet): "barge-pose",
            payloads.cmd_key(self.fleet): "fleet-cmd",
            payloads.clock_key(self.fleet): "sim-clock",
        }
        self._ignored_keys = {payloads.truth_key(self.fleet)}
        self._state_key = payloads.tug_state_key(self.fleet, tug_id)
        self._status_key = payloads.tug_status_key(self.fleet, tug_id)
        self._snapshot = self._drop_snapshot()

    def _drop_snapshot(self) -> dict[str, int]:
        counters = self.mavlink.counters
        snap = {key: counters[key] for key in (*DROP_KEYS, "internal_error")}
        snap.update({f"rejected:{k}": v for k, v in self.mavlink.rejections.items()})
        return snap

    def inbound(self, record: Inbound) -> tuple[list[Any], list[Outbound]]:
        if isinstance(record, TickIn):
            frames = self.mavlink.on_tick(record.t)
            return [Tick(t=record.t)], [MavlinkOut(record.t, f) for f in frames]
        if isinstance(record, MavlinkIn):
            events: list[Any] = list(self.mavlink.receive(record.data, record.t))
            snap = self._drop_snapshot()
            for key in sorted(snap):  # sorted: a fixed order of the InputDropped events
                for _ in range(snap[key] - self._snapshot.get(key, 0)):
                    events.append(InputDropped(t=record.t, channel="mavlink", reason=key))
            self._snapshot = snap
            return events, []
        if isinstance(record, ZenohIn):
            return self._zenoh(record), []
        raise TypeError(f"record: not an inbound record: {record!r}")

    def _zenoh(self, record: ZenohIn) -> list[Any]:
        t, key = record.t, record.key
        alive = payloads.parse_alive_key(key)
        if alive is not None:
            fleet, role, peer = alive
            if fleet != self.fleet:
                return [InputDropped(t=t, channel="zenoh", reason="fleet")]
            return [Liveliness(t=t, role=role, peer_id=peer, alive=record.kind == "put")]
        if record.kind != "put":
            return []  # a deleted sample carries no message
        tug_key = payloads.parse_tug_key(key)
        if tug_key is not None:
            fleet, key_id, leaf = tug_key
            if fleet != self.fleet:
                return [InputDropped(t=t, channel="zenoh", reason="fleet")]
            if leaf != "state":
                return []  # other tugs' status: for the operator, not the core
            kind = "tug-state"
        elif key in self._bus_kinds:
            kind, key_id = self._bus_kinds[key], ""
        elif key in self._ignored_keys:
            return []
        else:
            return [InputDropped(t=t, channel="zenoh", reason="key")]
        try:
            message = payloads.decode(kind, record.data)
        except DecodeError as err:
            return [InputDropped(t=t, channel="zenoh", reason=err.reason)]
        return [Received(t=t, message=message, key_id=key_id)]

    def outbound(self, command: Any, t: float) -> list[Outbound]:
        if isinstance(command, _VEHICLE_COMMANDS):
            return [MavlinkOut(t, self.mavlink.encode(command))]
        if isinstance(command, Publish):
            key = self._state_key if command.kind is PublishKind.STATE else self._status_key
            return [ZenohOut(t, key, payloads.encode(command.message))]
        if isinstance(command, LogRecord):
            return [LogOut(t, LOG_LEVEL_OF_KIND.get(command.kind, "info"), f"{command.kind}: {command.text}")]
        raise TypeError(f"command: the core returned something no codec knows: {command!r}")


def build(config: Any, tug_id: str) -> tuple[Any, TugCodecs]:
    """A fresh ``(TugCore, TugCodecs)`` for ``tug_id``: what the daemon and replay both start from.

    The core is built with its default estimator parameters and tuning: those are not in the
    config, so a daemon that changed them could not be replayed from its log.

    Raises:
        ConfigError: ``tug_id`` is not in the config.
    """
    from tugswarm.core.node import TugCore  # imported here: the core pulls in numpy, scipy, filterpy

    return TugCore(config, tug_id), TugCodecs(config, tug_id)
