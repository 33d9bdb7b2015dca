"""The zenoh side of a daemon: hermetic config, a polled bus, liveliness, and an emulated radio.

Rules (zenoh reference, verified pitfalls):
- `make_zenoh_config` ALWAYS disables multicast scouting and requires explicit endpoints: a
  default config scouts by UDP multicast, off loopback. It sets the session lease (default
  1000 ms): a frozen or partitioned node is noticed after ~0.95 lease, and it is the *frozen*
  node's own lease that counts, so every process must set it.
- Receiving is polled: each subscriber has a ``RingChannel`` (keeps the newest N, never blocks
  zenoh's RX thread) drained by `ZenohBus.poll` once per loop tick, stamped with the bus clock at
  drain time (so ``t_recv`` is late by at most one tick). No callbacks, no threads, no locks.
- Liveliness subscribers use a FIFO (presence changes are rare and must not be dropped) with
  ``history=True``; our own tokens are filtered out (pitfall 13).
- Close: `ZenohBus.close` (or ``with``) undeclares everything and closes the session. An unclosed
  session with a callback subscriber hangs interpreter exit; this module declares none.

The emulated radio (`RadioModel`) is a test/study tool applied to samples *after* they arrive and
before `poll` returns them: seeded Bernoulli loss and a fixed + uniformly jittered latency (jitter
can reorder samples, as a radio with retries would). Comms range is applied in the core.
"""

from __future__ import annotations

import heapq
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import zenoh

from tugswarm.codec.payloads import encoding_name
from tugswarm.transport.clock import Clock, MonotonicClock

__all__ = [
    "make_zenoh_config",
    "open_session",
    "encoding",
    "RadioModel",
    "RadioEmulator",
    "Received",
    "Presence",
    "ZenohBus",
]

_MODES = ("peer", "client", "router")
_PROTOCOLS = ("tcp", "tls", "udp", "quic", "unixsock-stream", "ws")


def make_zenoh_config(
    mode: str = "peer",
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    lease_ms: int = 1000,
) -> zenoh.Config:
    """A hermetic zenoh config: multicast scouting off, explicit endpoints, short lease.

    Args:
        mode: ``peer`` (mesh), ``client`` (of a router) or ``router``.
        listen: endpoints to accept on, e.g. ``["tcp/127.0.0.1:17447"]``.
        connect: endpoints to connect to.
        lease_ms: session lease [ms]; a silent peer is declared gone after ~0.95 of it.

    Raises:
        ValueError: unknown mode, malformed endpoint, no endpoint at all, a client with nothing to
            connect to, a router with nothing to listen on, or a lease outside 100..60000 ms.
    """
    if mode not in _MODES:
        raise ValueError(f"mode: must be one of {', '.join(_MODES)}, got {mode!r}")
    for name, endpoints in (("listen", listen), ("connect", connect)):
        for ep in endpoints:
            proto, sep, rest = ep.partition("/")
            if not sep or proto not in _PROTOCOLS or not rest:
                raise ValueError(f"{name}: endpoint {ep!r} must look like 'tcp/127.0.0.1:7447'")
    if not listen and not connect:
        raise ValueError("listen, connect: at least one explicit endpoint is required (no scouting)")
    if mode == "client" and not connect:
        raise ValueError("connect: a client needs a router (or peer) endpoint to connect to")
    if mode == "router" and not listen:
        raise ValueError("listen: a router needs an endpoint to listen on")
    if not 100 <= lease_ms <= 60000:
        raise ValueError(f"lease_ms: must be in 100..60000, got {lease_ms!r}")
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("listen/endpoints", json.dumps(list(listen)))
    c.insert_json5("connect/endpoints", json.dumps(list(connect)))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("transport/link/tx/lease", str(int(lease_ms)))
    # Reconnect quickly after a router or peer restart (reference §1 "Reconnect": ~0.2 s).
    c.insert_json5("connect/retry", json.dumps({"period_init_ms": 100, "period_max_ms": 1000,
                                                "period_increase_factor": 2}))
    return c


def open_session(config: zenoh.Config, retry_s: float = 0.0) -> zenoh.Session:
    """``zenoh.open`` that keeps retrying for ``retry_s`` seconds.

    A client-mode open fails at once when its router is not up yet (reference §1); a daemon
    started together with its router should wait for it rather than exit.
    """
    deadline = time.monotonic() + retry_s
    while True:
        try:
            return zenoh.open(config)
        except zenoh.ZError:
            if time.monotonic() >= deadline:
                raise
            time.sleep(0.2)


def encoding(kind: str) -> zenoh.Encoding:
    """``zenoh.Encoding("application/x-tugswarm-<kind>;v<N>")`` for a payload kind (N: the newest version, `payloads.encoding`)."""
    return zenoh.Encoding(encoding_name(kind))


@dataclass(frozen=True, slots=True)
class RadioModel:
    """An emulated radio on received samples (tests and studies only)."""

    loss: float = 0.0
    """Probability that a sample is lost, in [0, 1)."""
    latency_s: float = 0.0
    """Fixed one-way latency added [s]."""
    jitter_s: float = 0.0
    """Extra latency, uniform in [0, jitter_s] [s]."""
    seed: int = 0
    """Seed of the loss and jitter draws (numpy Generator)."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"loss: must be in [0, 1), got {self.loss!r}")
        if not (0.0 <= self.latency_s <= 60.0 and 0.0 <= self.jitter_s <= 60.0):
            raise ValueError(f"latency_s, jitter_s: must be in [0, 60] s, got {self.latency_s!r}, {self.jitter_s!r}")


class Received(NamedTuple):
    """One received sample."""

    t: float
    """Receive time [s] on the bus clock (with the radio: the emulated arrival time)."""
    key: str
    payload: bytes


class Presence(NamedTuple):
    """A liveliness change."""

    t: float
    key: str
    alive: bool
    """True: the token appeared (or existed when we subscribed); False: it vanished."""


class RadioEmulator:
    """Applies a `RadioModel` to a stream of received samples; deterministic for a seed."""

    def __init__(self, model: RadioModel) -> None:
        self.model = model
        self.lost = 0
        self._rng = np.random.default_rng(model.seed)
        self._pending: list[tuple[float, int, Received]] = []
        self._n = 0

    def admit(self, sample: Received) -> None:
        """A sample arrived at ``sample.t``: lose it, or hold it until its emulated arrival."""
        m = self.model
        if m.loss and self._rng.random() < m.loss:
            self.lost += 1
            return
        delay = m.latency_s + (self._rng.uniform(0.0, m.jitter_s) if m.jitter_s else 0.0)
        self._n += 1
        heapq.heappush(self._pending, (sample.t + delay, self._n, sample))

    def release(self, now: float) -> list[Received]:
        """Samples whose emulated arrival time is <= ``now``, stamped with it, oldest first."""
        out = []
        while self._pending and self._pending[0][0] <= now:
            t, _n, s = heapq.heappop(self._pending)
            out.append(Received(t, s.key, s.payload))
        return out

    @property
    def in_flight(self) -> int:
        """Samples admitted but not yet released."""
        return len(self._pending)


class ZenohBus:
    """A zenoh session used from one loop thread: publish, poll subscriptions, watch liveliness.

    Args:
        session: an open session (see `make_zenoh_config`, `open_session`); the bus owns it and
            closes it in `close`.
        clock: stamps received samples (default `MonotonicClock`; a `SimClockFollower` under sim time).
        radio: emulate a lossy, late radio on subscriptions declared with ``radio=True``.
    """

    def __init__(self, session: zenoh.Session, *, clock: Clock | None = None, radio: RadioModel | None = None) -> None:
        self.session = session
        self.clock: Clock = clock or MonotonicClock()
        self.radio = RadioEmulator(radio) if radio is not None else None
        self._publishers: dict[str, Any] = {}
        self._subscribers: list[tuple[Any, bool]] = []
        self._watchers: list[Any] = []
        self._tokens: dict[str, Any] = {}
        self._closed = False
        self.received = 0
        """Samples drained from the subscriptions (before radio loss)."""

    @classmethod
    def open(cls, mode: str = "peer", listen: Sequence[str] = (), connect: Sequence[str] = (), lease_ms: int = 1000,
             *, retry_s: float = 0.0, clock: Clock | None = None, radio: RadioModel | None = None) -> ZenohBus:
        """`make_zenoh_config` + `open_session` + a bus around it."""
        return cls(open_session(make_zenoh_config(mode, listen, connect, lease_ms), retry_s), clock=clock, radio=radio)

    # ------------------------------------------------------------ publish

    def declare_publisher(self, key: str, kind: str | None = None, *, reliable: bool = False) -> Any:
        """Declare (once) and return the publisher of ``key``.

        Args:
            kind: payload kind, for the encoding ``application/x-tugswarm-<kind>;v<N>`` (`payloads.encoding`).
            reliable: congestion control BLOCK instead of DROP (for commands: a dropped "hold" matters;
                state streams are better dropped than delayed).
        """
        pub = self._publishers.get(key)
        if pub is None:
            pub = self.session.declare_publisher(
                key,
                encoding=encoding(kind) if kind else zenoh.Encoding.APPLICATION_OCTET_STREAM,
                congestion_control=zenoh.CongestionControl.BLOCK if reliable else zenoh.CongestionControl.DROP,
            )
            self._publishers[key] = pub
        return pub

    def put(self, key: str, payload: bytes, kind: str | None = None) -> None:
        """Publish ``payload`` on ``key`` (declaring its publisher on first use)."""
        self.declare_publisher(key, kind).put(payload)

    # ------------------------------------------------------------ subscribe / poll

    def subscribe(self, key_expr: str, *, capacity: int = 1024, radio: bool = False, remote_only: bool = True) -> None:
        """Subscribe to ``key_expr``; its samples come out of `poll`.

        Args:
            capacity: ring size; when more arrive between two polls the oldest are dropped.
            radio: pass these samples through the emulated radio (if the bus has one).
            remote_only: do not receive this session's own puts.
        """
        sub = self.session.declare_subscriber(
            key_expr,
            zenoh.handlers.RingChannel(capacity),
            allowed_origin=zenoh.Locality.REMOTE if remote_only else zenoh.Locality.ANY,
        )
        self._subscribers.append((sub, radio and self.radio is not None))

    def poll(self) -> list[Received]:
        """Drain every subscription: the samples received since the last poll, oldest first."""
        if self._closed:
            return []
        now = self.clock.now()
        direct: list[Received] = []
        for sub, via_radio in self._subscribers:
            while (sample := sub.try_recv()) is not None:
                self.received += 1
                got = Received(now, str(sample.key_expr), sample.payload.to_bytes())
                if via_radio:
                    assert self.radio is not None
                    self.radio.admit(got)
                else:
                    direct.append(got)
        if self.radio is None:
            return direct
        released = self.radio.release(now)
        return released + direct if released else direct  # released ones are stamped <= now

    # ------------------------------------------------------------ liveliness

    def declare_token(self, key: str) -> None:
        """Announce our presence at ``key`` until `undeclare_token` or close."""
        if key not in self._tokens:
            self._tokens[key] = self.session.liveliness().declare_token(key)

    def undeclare_token(self, key: str) -> None:
        """Withdraw a token now (neighbours see a DELETE at once)."""
        token = self._tokens.pop(key, None)
        if token is not None:
            token.undeclare()

    def watch(self, key_expr: str) -> None:
        """Report liveliness tokens matching ``key_expr`` (existing ones too) through `poll_presence`."""
        self._watchers.append(
            self.session.liveliness().declare_subscriber(key_expr, zenoh.handlers.FifoChannel(4096), history=True)
        )

    def poll_presence(self) -> list[Presence]:
        """Liveliness changes since the last call (our own tokens excluded)."""
        if self._closed:
            return []
        now = self.clock.now()
        out = []
        for watcher in self._watchers:
            while (sample := watcher.try_recv()) is not None:
                key = str(sample.key_expr)
                if key not in self._tokens:
                    out.append(Presence(now, key, sample.kind == zenoh.SampleKind.PUT))
        return out

    # ------------------------------------------------------------ close

    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            for entity in [*self._tokens.values(), *self._watchers, *(s for s, _r in self._subscribers),
                           *self._publishers.values()]:
                try:
                    entity.undeclare()
                except zenoh.ZError:
                    pass  # already gone with a dead session
        finally:
            self._tokens.clear()
            self._watchers.clear()
            self._subscribers.clear()
            self._publishers.clear()
            self.session.close()

    def __enter__(self) -> ZenohBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
