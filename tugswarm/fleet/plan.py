"""The fleet's process plan: config -> the processes a launch starts, their argv, env and ports. PURE.

`plan(config, config_path, run_dir, options)` returns one `ProcessSpec` per child, in start order:

    router            (zenoh.topology = "star" with zenoh.start_router and no external routers)
    sitl              (sitl.enabled): the simulator, its UDP endpoints, sim clock and ground truth
    barge             the barge bridge (tracker MAVLink pose -> zenoh), its tlog in RUN_DIR/barge
    <tug id> ...      one daemon per tug, config order, each with ``--log-dir RUN_DIR/tugs/<id>``

A launch stops them in the reverse order: the tug daemons first, while the SITL (or the real
autopilots) still listens to the HOLD each daemon sends on SIGTERM, the router last.

Ports come from the config and nothing else (the ap-swarm-launcher pattern, a pure argv/port
planner apart from the supervisor): UDP ``sitl.base_port + sitl.port_stride * i`` for the SITL's
endpoints (tug i, then the barge tracker at i = N), the zenoh TCP ports of
`tugswarm.zenoh_plan.listen_ports`, and the UDP port of any ``udpin:`` autopilot address (a real
vehicle that calls the daemon). Every child is a ``python -m`` of this interpreter, so a launch
needs nothing on ``PATH``. The children read the *resolved* config the launch wrote into the run
directory (`config_path`), so every process runs on exactly the same values.

Time: with the SITL, every process runs on sim time (the SITL publishes ``SimClock``, daemons get
``--clock sim``); with real vehicles (``[sitl] enabled = false``) on the monotonic clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from tugswarm import zenoh_plan

__all__ = ["Port", "ProcessSpec", "LaunchOptions", "plan", "fleet_ports", "tug_log_dir", "SITL_MODULE"]

SITL_MODULE = "tugswarm.fleet.sitl_node"
"""The SITL as a launch runs it: ``python -m sitl``'s simulator plus its zenoh clock and truth."""

Role = Literal["router", "sitl", "barge", "tug"]


@dataclass(frozen=True, slots=True)
class Port:
    """One port a process binds."""

    proto: Literal["tcp", "udp"]
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.proto}/{self.host}:{self.port}"


@dataclass(frozen=True, slots=True)
class ProcessSpec:
    """One child process of a launch."""

    name: str
    """Unique in the launch; the prefix of its output lines (``[tug1] ...``)."""
    role: Role
    argv: tuple[str, ...]
    env: tuple[tuple[str, str], ...]
    """Variables added to the launcher's environment."""
    ports: tuple[Port, ...]
    """Ports the process binds (checked free before the launch and after it)."""
    restartable: bool
    """Whether the ``[run] restart`` policy applies (never the SITL: a new world is a new run)."""

    def env_dict(self) -> dict[str, str]:
        return dict(self.env)


@dataclass(frozen=True, slots=True)
class LaunchOptions:
    """What the command line adds to the config."""

    python: str = "python3"
    """The interpreter of every child (the launcher passes ``sys.executable``)."""
    speed: float = 1.0
    """Sim seconds per wall second (SITL pacing)."""
    status_every_s: float = 0.0
    """SITL status line period (0 = none)."""
    sync: bool = True
    """The SITL's sync points (a deterministic position -> setpoint loop in sim time); False: ``--sync-timeout 0``."""

    def __post_init__(self) -> None:
        if not 0.0 < self.speed <= 1000.0:
            raise ValueError(f"speed: must be in (0, 1000] for a live launch (lock-step runs unpaced), got {self.speed!r}")
        if not self.python:
            raise ValueError("python: the interpreter path must not be empty")


_ENV: tuple[tuple[str, str], ...] = (
    ("PYTHONUNBUFFERED", "1"),  # line-by-line output, so prefixed lines interleave in time order
    ("MAVLINK20", "1"),
    ("MAVLINK_DIALECT", "ardupilotmega"),
)


def tug_log_dir(run_dir: str, tug_id: str) -> str:
    """``RUN_DIR/tugs/<id>`` (the layout of docs/logs.md)."""
    return f"{run_dir.rstrip('/')}/tugs/{tug_id}"


def _zenoh_ports(config: Any, role: str, index: int = 0) -> tuple[Port, ...]:
    host = config.zenoh.host
    out = []
    for ep in zenoh_plan.plan(config, role, index).listen:
        port = int(ep.rsplit(":", 1)[1])
        out.append(Port("tcp", host, port))
    return tuple(out)


def _udpin_ports(address: str | None) -> tuple[Port, ...]:
    """A ``udpin:``/``udp:`` autopilot address binds its port on this machine (a real vehicle calls in)."""
    scheme, _, rest = (address or "").partition(":")
    host, _, port = rest.rpartition(":")
    if scheme in ("udpin", "udp") and port.isdigit():
        return (Port("udp", host or "0.0.0.0", int(port)),)
    return ()


def _starts_router(config: Any) -> bool:
    z = config.zenoh
    return z.topology == "star" and z.start_router and not z.routers


def _cli(options: LaunchOptions, *args: str) -> tuple[str, ...]:
    return (options.python, "-m", "tugswarm.cli", *args)


def plan(config: Any, config_path: str, run_dir: str, options: LaunchOptions | None = None) -> list[ProcessSpec]:
    """The processes of a launch, in start order (see the module doc).

    Args:
        config: the resolved `tugswarm.config.FleetConfig`.
        config_path: the TOML every child reads (the run directory's ``config.toml``).
        run_dir: the run directory (logs go to ``RUN_DIR/tugs/<id>``, SITL truth to ``RUN_DIR/sitl``).
        options: interpreter, speed.

    Raises:
        ValueError: two processes would bind the same port, or two would have the same name.
    """
    opts = options or LaunchOptions()
    sim = config.sitl.enabled
    clock = "sim" if sim else "monotonic"
    specs: list[ProcessSpec] = []
    if _starts_router(config):
        specs.append(ProcessSpec("router", "router", _cli(opts, "router", config_path), _ENV,
                                 _zenoh_ports(config, "router", 0), restartable=True))
    if sim:
        n = len(config.tugs)
        udp = tuple(Port("udp", config.sitl.host, config.sitl.port(i)) for i in range(n + 1))
        argv = (opts.python, "-m", SITL_MODULE, config_path, "--speed", f"{opts.speed:g}", "--run-dir", run_dir)
        if opts.status_every_s > 0:
            argv += ("--status", f"{opts.status_every_s:g}")
        if not opts.sync:
            argv += ("--sync-timeout", "0")
        specs.append(ProcessSpec("sitl", "sitl", argv, _ENV, udp + _zenoh_ports(config, "sitl"), restartable=False))
    barge = _cli(opts, "barge", config_path, "--clock", clock, "--log-dir", run_dir)  # DIR/barge/telemetry.tlog
    specs.append(ProcessSpec("barge", "barge", barge, _ENV,
                             _zenoh_ports(config, "barge") + _udpin_ports(config.barge.mavlink), restartable=True))
    for i, tug in enumerate(config.tugs):
        argv = _cli(opts, "tug", config_path, "--id", tug.id, "--log-dir", tug_log_dir(run_dir, tug.id), "--clock", clock)
        ports = _zenoh_ports(config, "tug", i) + _udpin_ports(tug.mavlink)
        specs.append(ProcessSpec(tug.id, "tug", argv, _ENV, ports, restartable=True))
    _check(specs, config)
    return specs


def fleet_ports(config: Any, specs: list[ProcessSpec]) -> tuple[Port, ...]:
    """Every port of the launch: the children's and the launcher's own zenoh listener (peer slot 0)."""
    own = _zenoh_ports(config, "launcher") if config.zenoh.topology == "peer" else ()
    return tuple(p for s in specs for p in s.ports) + own


def _check(specs: list[ProcessSpec], config: Any) -> None:
    names = [s.name for s in specs]
    for i, name in enumerate(names):
        if names.index(name) != i:
            raise ValueError(f"tugs: a tug id {name!r} clashes with the launch's own process of that name")
    seen: dict[tuple[str, int], str] = {}
    own = _zenoh_ports(config, "launcher") if config.zenoh.topology == "peer" else ()
    for owner, ports in [("launcher", own), *((s.name, s.ports) for s in specs)]:
        for p in ports:
            key = (p.proto, p.port)
            if key in seen:
                raise ValueError(f"ports: {p} is planned for both {seen[key]} and {owner} "
                                 "(move sitl.base_port or zenoh.base_port apart)")
            seen[key] = owner
