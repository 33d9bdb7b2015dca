"""Who listens where and connects to whom on zenoh: config + role + index -> one session's endpoints.

PURE (no zenoh import): the shells turn a `SessionPlan` into a session with
`tugswarm.transport.zenoh_bus.make_zenoh_config`, which always disables multicast scouting. Every
plan names explicit ``tcp/<zenoh.host>:<port>`` endpoints; nothing is ever discovered by scouting.

Two topologies (``[zenoh] topology``; the reference measured both on this machine):

``peer`` (a few tugs): a full mesh with explicit endpoints. Every long-lived process has a *slot*
and listens on ``base_port + slot``::

    slot 0        launcher (the seed; optional: nobody minds if it is absent)
    slot 1 + i    tug i (config order)
    slot 1 + N    barge bridge
    slot 2 + N    SITL (clock and ground truth)

and connects to every slot *below* its own, so each pair of processes has exactly one connector
(the later slot) and a restarted process, whichever it is, re-forms its links by itself: zenoh
peers keep retrying a connect endpoint that is down. Short-lived tools (``operator``) listen
nowhere and connect to every slot.

``star`` (large fleets, several machines): every process is a ``client`` of the routers, which are
``zenoh.routers`` if given, else one router at ``tcp/<host>:<base_port>``. A client connects to the
first router that answers (the others are its fail-over). Router ``index`` listens on its own
endpoint and links to the routers before it in the list. A 50-node peer mesh saturates two cores
(all-to-all links); a star does not.

The SITL's slot exists because it publishes the sim clock and its ground truth on the fleet's zenoh.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

__all__ = ["ROLES", "SessionPlan", "plan", "plan_tug", "peer_slot", "router_endpoints", "listen_ports", "endpoint"]

ROLES = ("tug", "barge", "sitl", "operator", "launcher", "router")
"""Roles a process can have on the fleet's zenoh."""

Mode = Literal["peer", "client", "router"]


@dataclass(frozen=True, slots=True)
class SessionPlan:
    """One process's zenoh session: what `make_zenoh_config` needs."""

    role: str
    index: int
    mode: Mode
    listen: tuple[str, ...]
    connect: tuple[str, ...]
    lease_ms: int

    def describe(self) -> str:
        """A one-line summary for logs and ``--help``-style banners."""
        listen = ",".join(self.listen) or "-"
        connect = ",".join(self.connect) or "-"
        return f"zenoh {self.mode} listen={listen} connect={connect} lease={self.lease_ms}ms"


def endpoint(host: str, port: int) -> str:
    """``tcp/<host>:<port>`` (IPv6 hosts in brackets).

    Raises:
        ValueError: the port is outside 1..65535.
    """
    if not 1 <= port <= 65535:
        raise ValueError(f"port: must be in 1..65535, got {port}")
    return f"tcp/[{host}]:{port}" if ":" in host else f"tcp/{host}:{port}"


def _check_index(role: str, index: int, count: int) -> None:
    if not 0 <= index < count:
        raise ValueError(f"index: {role} index must be in 0..{count - 1}, got {index}")


def peer_slot(config: Any, role: str, index: int = 0) -> int:
    """The listening slot of a long-lived process in the peer mesh (see the module doc).

    Raises:
        ValueError: the role has no slot (``operator``, ``router``) or the index is out of range.
    """
    n = len(config.tugs)
    if role == "launcher":
        return 0
    if role == "tug":
        _check_index(role, index, n)
        return 1 + index
    if role == "barge":
        return 1 + n
    if role == "sitl":
        return 2 + n
    raise ValueError(f"role: {role!r} has no listening slot in a peer mesh")


def router_endpoints(config: Any) -> tuple[str, ...]:
    """The star's routers: ``zenoh.routers``, or the one local router at ``base_port``."""
    z = config.zenoh
    return tuple(z.routers) if z.routers else (endpoint(z.host, z.base_port),)


def plan(config: Any, role: str, index: int = 0) -> SessionPlan:
    """The zenoh session of one process of the fleet.

    Args:
        config: a `tugswarm.config.FleetConfig`.
        role: one of `ROLES`.
        index: the tug's index in config order (``tug``), or the router's index in
            `router_endpoints` (``router``); 0 for the others.

    Raises:
        ValueError: naming the role, index or topology that does not fit.
    """
    if role not in ROLES:
        raise ValueError(f"role: must be one of {', '.join(ROLES)}, got {role!r}")
    z = config.zenoh
    if z.topology == "star":
        routers = router_endpoints(config)
        if role == "router":
            _check_index(role, index, len(routers))
            return SessionPlan(role, index, "router", (routers[index],), routers[:index], z.lease_ms)
        if role == "tug":
            _check_index(role, index, len(config.tugs))
        return SessionPlan(role, index, "client", (), routers, z.lease_ms)
    if role == "router":
        raise ValueError("role: a peer mesh has no router (set zenoh.topology = \"star\")")
    n_slots = 3 + len(config.tugs)
    all_slots = tuple(endpoint(z.host, z.base_port + s) for s in range(n_slots))
    if role == "operator":
        return SessionPlan(role, index, "peer", (), all_slots, z.lease_ms)
    slot = peer_slot(config, role, index)
    return SessionPlan(role, index, "peer", (all_slots[slot],), all_slots[:slot], z.lease_ms)


def plan_tug(config: Any, tug_id: str) -> SessionPlan:
    """`plan` for the tug with id ``tug_id``.

    Raises:
        ConfigError: no such tug (the message lists the known ids).
    """
    return plan(config, "tug", config.tug_index(tug_id))


def listen_ports(config: Any) -> tuple[int, ...]:
    """Every TCP port the fleet's processes listen on at ``zenoh.host`` (for a launcher's port check)."""
    z = config.zenoh
    if z.topology == "star":
        if z.routers:
            return ()  # the routers' own machines decide; a launcher checks the endpoints it starts
        return (z.base_port,)
    return tuple(z.base_port + s for s in range(3 + len(config.tugs)))
