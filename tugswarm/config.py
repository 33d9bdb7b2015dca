"""The fleet configuration: one TOML file for the launcher, the SITL, every tug daemon and the studies.

The same file a tug's companion computer reads on a real boat. Parsed once, with stdlib ``tomllib``,
into frozen dataclasses (nothing past this module reads a dict); every error names the file and the
key path (``configs/demo.toml: tugs[2].sysid: must be an integer``) and nothing is touched before the
whole file has validated.

Layering (the crazyswarm2 pattern): keys in ``[tug_defaults]`` fill what a ``[[tugs]]`` entry leaves
out; a tug without a ``mavlink`` address gets its SITL endpoint from the one port formula
``sitl.base_port + sitl.port_stride * index`` (the barge tracker is index N).

Units are SI with the unit in the key name; angles are degrees in the file only (``_deg``) and
radians everywhere after loading.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

from tugswarm.configschema import ConfigError, build_section, to_table
from tugswarm.core.field_params import FieldParams
from tugswarm.core.frames import GeoOrigin
from tugswarm.core.geometry import Hull

__all__ = [
    "ConfigError",
    "FleetConfig",
    "FleetSection",
    "BargeSection",
    "ControllerSection",
    "TugSection",
    "ZenohSection",
    "RatesSection",
    "TimeoutsSection",
    "RadioSection",
    "SitlSection",
    "RunSection",
    "KinematicSection",
    "load_config",
    "parse_config",
    "apply_overrides",
    "config_to_table",
    "SCHEMA_VERSION",
]

SCHEMA_VERSION = 1


@dataclass(frozen=True, slots=True)
class FleetSection:
    name: str
    """Fleet name; the zenoh key space is ``tugswarm/<name>/...``."""
    seed: int = 0
    """Seed of every random draw of a run (SITL noise, radio loss, study starts)."""

    def __post_init__(self) -> None:
        if not self.name or not all(c.isalnum() or c in "-_" for c in self.name):
            raise ValueError(f"name: must be a non-empty word of letters, digits, '-' or '_', got {self.name!r}")


@dataclass(frozen=True, slots=True)
class BargeSection:
    vertices_m: tuple[tuple[float, float], ...]
    """Hull polygon in the barge body frame (origin = centre of mass, x forward) [m]."""
    start_xy_m: tuple[float, float] = (0.0, 0.0)
    """SITL start position in the world frame [m]."""
    start_yaw_deg: float = 0.0
    """SITL start yaw (CCW from east) [deg]."""
    sysid: int = 200
    """MAVLink system id of the barge's pose tracker."""
    mavlink: str | None = None
    """Address of the barge tracker (pymavlink form); None = the SITL endpoint."""

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid: must be in 1..255, got {self.sysid}")

    @property
    def hull(self) -> Hull:
        return Hull.from_vertices(self.vertices_m)


@dataclass(frozen=True, slots=True)
class ControllerSection:
    law: str = "paper"
    """Control law by name (see :mod:`tugswarm.core.laws`); ``paper`` is the reference."""
    vmax_mps: float = 0.3
    """Speed limit applied to the field velocity [m/s]."""
    capture_tolerance_m: float = 0.02
    """Distance to the hull at which a tug counts as in contact without an attachment report [m]."""
    spacing_tolerance_m: float = 0.05
    """Wanted spacing tolerance below dmin; a nu below eq. (15)'s bound for it gets a warning [m]."""
    heading_hold_speed_mps: float = 0.03
    """Below this commanded speed the tug keeps its current heading instead of steering to the velocity."""
    law_options: dict[str, bool | int | float | str] = field(default_factory=dict)
    """``[controller.law_options]``: keyword options of ``law`` (``make_law(law, **law_options)``), e.g.
    ``corner_steer = false`` for ``capture``; checked against the law's own parameters and their types at
    load (:func:`tugswarm.core.laws.law_options`). Empty = the law's defaults."""

    def __post_init__(self) -> None:
        for name in ("vmax_mps", "capture_tolerance_m", "spacing_tolerance_m", "heading_hold_speed_mps"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")

    def build_law(self, name: str | None = None) -> Any:
        """The law ``name`` (default: :attr:`law`) as this section configures it: ``law_options`` belong to
        :attr:`law` alone, so another law (``tugswarm study --laws``) runs on its defaults."""
        from tugswarm.core.laws import make_law  # (the law registry imports the core's laws)

        name = self.law if name is None else name
        return make_law(name, **(self.law_options if name == self.law else {}))


@dataclass(frozen=True, slots=True)
class TugSection:
    id: str
    """Tug name, unique in the fleet (used in zenoh keys)."""
    sysid: int
    """MAVLink system id of the tug's autopilot (the daemon uses the same id, compid 191)."""
    mavlink: str | None = None
    """Autopilot address: ``udpout:H:P``, ``udpin:H:P``, ``tcp:H:P`` or ``/dev/ttyX:BAUD``; None = SITL."""
    start_xy_m: tuple[float, float] = (0.0, 0.0)
    """SITL start position in the world frame [m]."""
    start_yaw_deg: float = 0.0
    """SITL start yaw (CCW from east) [deg]."""

    def __post_init__(self) -> None:
        if not self.id or len(self.id.encode()) > 16 or not all(c.isalnum() or c in "-_" for c in self.id):
            raise ValueError(f"id: must be 1-16 letters, digits, '-' or '_', got {self.id!r}")
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid: must be in 1..255, got {self.sysid}")


@dataclass(frozen=True, slots=True)
class ZenohSection:
    topology: Literal["peer", "star"] = "peer"
    """``peer``: a mesh for a few tugs; ``star``: every session a client of router(s), for large fleets."""
    host: str = "127.0.0.1"
    """Address the fleet's zenoh endpoints bind to on this machine."""
    base_port: int = 17447
    """First TCP port of the fleet's zenoh endpoints (router or peer seeds)."""
    routers: tuple[str, ...] = ()
    """Explicit router endpoints (``tcp/host:port``) for a star across machines; empty = one local router."""
    start_router: bool = True
    """Whether the launcher starts the local router of a star (``tugswarm router CONFIG``)."""
    lease_ms: int = 1000
    """Session lease: a frozen or partitioned node is noticed after about this long."""

    def __post_init__(self) -> None:
        if not 1024 <= self.base_port <= 65000:
            raise ValueError(f"base_port: must be in 1024..65000, got {self.base_port}")
        if not 200 <= self.lease_ms <= 10000:
            raise ValueError(f"lease_ms: must be in 200..10000, got {self.lease_ms}")


@dataclass(frozen=True, slots=True)
class RatesSection:
    control_hz: float = 10.0
    """Field evaluation and velocity setpoints (well above Rover's 3 s guided timeout)."""
    state_hz: float = 10.0
    """Own-state publication to the neighbours."""
    status_hz: float = 1.0
    """Status publication (phase, health, counters)."""
    barge_hz: float = 10.0
    """Barge pose publication by the barge bridge."""

    def __post_init__(self) -> None:
        for name in ("control_hz", "state_hz", "status_hz", "barge_hz"):
            value = getattr(self, name)
            if not 0.1 <= value <= 100.0:
                raise ValueError(f"{name}: must be in 0.1..100 Hz, got {value}")
        if self.control_hz < 1.0:
            raise ValueError(f"control_hz: must be >= 1 Hz so setpoints beat Rover's 3 s timeout, got {self.control_hz}")


@dataclass(frozen=True, slots=True)
class TimeoutsSection:
    own_position_s: float = 1.0
    """Own GPS older than this: HOLD."""
    barge_s: float = 1.5
    """Barge pose older than this: HOLD."""
    neighbour_s: float = 1.0
    """A neighbour within ds silent for this long: HOLD."""
    link_s: float = 3.0
    """No autopilot heartbeat for this long: link lost."""

    def __post_init__(self) -> None:
        for name in ("own_position_s", "barge_s", "neighbour_s", "link_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True, slots=True)
class RadioSection:
    """The neighbour radio as tests and studies emulate it (no effect on a real radio)."""

    comms_range_m: float | None = None
    """Messages from tugs farther than this are not heard; None = unlimited."""
    latency_s: float = 0.0
    """Added one-way latency of neighbour messages."""
    loss: float = 0.0
    """Probability that a neighbour message is lost."""

    def __post_init__(self) -> None:
        if self.comms_range_m is not None and not self.comms_range_m > 0:
            raise ValueError(f"comms_range_m: must be > 0, got {self.comms_range_m}")
        if not 0.0 <= self.latency_s <= 5.0:
            raise ValueError(f"latency_s: must be in 0..5 s, got {self.latency_s}")
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"loss: must be in [0, 1), got {self.loss}")


@dataclass(frozen=True, slots=True)
class SitlSection:
    enabled: bool = True
    """False when the config points at real vehicles: the launcher then starts no simulator."""
    host: str = "127.0.0.1"
    """Address the SITL's MAVLink endpoints bind to."""
    base_port: int = 14600
    """Port of tug 0's autopilot endpoint."""
    port_stride: int = 10
    """Port step between endpoints: vehicle index i listens on base_port + port_stride * i."""
    physics_hz: float = 100.0
    """Physics step rate."""
    client_timeout_s: float = 10.0
    """An endpoint keeps sending to a client for this long after its last packet."""
    autopilot_params: tuple[tuple[str, float], ...] = ()
    """ArduPilot parameters for every emulated tug autopilot, like a ``.parm`` file:
    ``[["WP_SPEED", 0.4], ["LOIT_RADIUS", 0.2]]`` (names are checked by the SITL; see docs/sitl.md)."""

    def __post_init__(self) -> None:
        if not self.client_timeout_s > 0:
            raise ValueError(f"client_timeout_s: must be > 0, got {self.client_timeout_s}")
        for i, (name, value) in enumerate(self.autopilot_params):
            if not name or not math.isfinite(value):
                raise ValueError(f"autopilot_params: entry {i} must be [NAME, finite number], got {[name, value]}")
        if not 1024 <= self.base_port <= 65000:
            raise ValueError(f"base_port: must be in 1024..65000, got {self.base_port}")
        if not 1 <= self.port_stride <= 100:
            raise ValueError(f"port_stride: must be in 1..100, got {self.port_stride}")
        if not 10.0 <= self.physics_hz <= 1000.0:
            raise ValueError(f"physics_hz: must be in 10..1000, got {self.physics_hz}")

    def port(self, index: int) -> int:
        """The UDP port of vehicle ``index`` (tugs 0..N-1 in config order, the barge tracker N)."""
        return self.base_port + self.port_stride * index


@dataclass(frozen=True, slots=True)
class RunSection:
    timeout_s: float = 300.0
    """A launch ends after this much (sim) time even without grasp."""
    restart: Literal["never", "on-failure"] = "on-failure"
    """What the launcher does when a daemon crashes."""
    max_restarts: int = 3
    """Restarts per daemon before the launcher gives up on it."""
    runs_dir: str = "runs"
    """Where run directories are created (relative to the working directory)."""

    def __post_init__(self) -> None:
        if not self.timeout_s > 0:
            raise ValueError(f"timeout_s: must be > 0, got {self.timeout_s}")


@dataclass(frozen=True, slots=True)
class KinematicSection:
    """The paper's kinematic model (``tugswarm paper``, ``tugswarm study``): robots integrate the control
    law in the barge body frame, no boat dynamics (:mod:`tugswarm.core.swarm`). Capture uses
    ``controller.capture_tolerance_m``; the law is ``controller.law``."""

    robots: int = 0
    """Robots in the model; 0 = one per ``[[tugs]]`` entry, starting where that tug starts."""
    dt_s: float = 0.05
    """Integration step [s]."""
    horizon_s: float = 300.0
    """Simulated time per run [s]."""
    speed_limit_mps: float | None = None
    """Robot speed limit [m/s]; absent = the paper's unlimited integrator (``controller.vmax_mps`` is the tugs')."""
    step_fraction: float = 0.25
    """Largest step as a fraction of a robot's clearance (the no-tunnelling rule), in (0, 0.5)."""
    stall_speed_mps: float | None = None
    """Stop a run early once every free robot is slower than this [m/s]; absent = run to the horizon."""
    start_centre_m: tuple[float, float] = (0.0, 0.0)
    """Centre of the random start region, barge frame [m]."""
    start_radii_m: tuple[float, float] = (2.0, 3.0)
    """Inner and outer radius of the start annulus around ``start_centre_m`` [m] (inner 0: a disc)."""
    start_spacing_m: float | None = None
    """Smallest distance between two starting robots [m]; absent = ``field.dmin``."""

    def __post_init__(self) -> None:
        if self.robots < 0:
            raise ValueError(f"robots: must be >= 0, got {self.robots}")
        for name in ("dt_s", "horizon_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")
        if self.dt_s > self.horizon_s:
            raise ValueError(f"dt_s: must not exceed horizon_s = {self.horizon_s}, got {self.dt_s}")
        for name in ("speed_limit_mps", "stall_speed_mps", "start_spacing_m"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ValueError(f"{name}: must be > 0, got {value}")
        if not 0.0 < self.step_fraction < 0.5:
            raise ValueError(f"step_fraction: must be in (0, 0.5), got {self.step_fraction}")
        inner, outer = self.start_radii_m
        if not 0.0 <= inner < outer:
            raise ValueError(f"start_radii_m: must be [inner, outer] with 0 <= inner < outer, got {list(self.start_radii_m)}")


@dataclass(frozen=True, slots=True)
class FleetConfig:
    fleet: FleetSection
    origin: GeoOrigin
    barge: BargeSection
    field: FieldParams
    tugs: tuple[TugSection, ...] = ()
    schema_version: int = SCHEMA_VERSION
    controller: ControllerSection = field(default_factory=ControllerSection)
    zenoh: ZenohSection = field(default_factory=ZenohSection)
    rates: RatesSection = field(default_factory=RatesSection)
    timeouts: TimeoutsSection = field(default_factory=TimeoutsSection)
    radio: RadioSection = field(default_factory=RadioSection)
    sitl: SitlSection = field(default_factory=SitlSection)
    run: RunSection = field(default_factory=RunSection)
    kinematic: KinematicSection = field(default_factory=KinematicSection)
    source: str = "<config>"
    """The file the configuration came from (for messages)."""

    def __post_init__(self) -> None:
        if self.schema_version != SCHEMA_VERSION:
            raise ValueError(f"schema_version: this tugswarm reads version {SCHEMA_VERSION}, got {self.schema_version}")

    @property
    def hull(self) -> Hull:
        return self.barge.hull

    def tug(self, tug_id: str) -> TugSection:
        for tug in self.tugs:
            if tug.id == tug_id:
                return tug
        raise ConfigError(self.source, "tugs", f"no tug with id {tug_id!r} (known: {', '.join(t.id for t in self.tugs)})")

    def tug_index(self, tug_id: str) -> int:
        return self.tugs.index(self.tug(tug_id))

    @property
    def barge_mavlink(self) -> str:
        return self.barge.mavlink or f"udpout:{self.sitl.host}:{self.sitl.port(len(self.tugs))}"


def _check_fleet(cfg: FleetConfig, file: str) -> None:
    ids = [t.id for t in cfg.tugs]
    for i, tug_id in enumerate(ids):
        if ids.index(tug_id) != i:
            raise ConfigError(file, f"tugs[{i}].id", f"duplicate tug id {tug_id!r}")
    sysids = [t.sysid for t in cfg.tugs] + [cfg.barge.sysid]
    for i, sysid in enumerate(sysids[:-1]):
        if sysids.index(sysid) != i:
            raise ConfigError(file, f"tugs[{i}].sysid", f"duplicate system id {sysid}")
    if cfg.barge.sysid in sysids[:-1]:
        raise ConfigError(file, "barge.sysid", f"system id {cfg.barge.sysid} is also a tug's")
    try:
        hull = cfg.barge.hull
    except ValueError as err:
        raise ConfigError(file, "barge.vertices_m", str(err)) from None
    try:
        cfg.field.validate_against(hull)
    except ValueError as err:
        raise ConfigError(file, "field", str(err)) from None
    radius = cfg.field.workspace_radius
    for i, tug in enumerate(cfg.tugs):
        offset = math.hypot(tug.start_xy_m[0] - cfg.barge.start_xy_m[0], tug.start_xy_m[1] - cfg.barge.start_xy_m[1])
        if offset >= radius:
            raise ConfigError(file, f"tugs[{i}].start_xy_m", f"starts {offset:.2f} m from the barge, outside the workspace radius {radius} m")
    try:
        from tugswarm.core.laws import LAWS
    except ImportError:  # the law registry is optional while the project is assembled
        return
    if cfg.controller.law not in LAWS:
        raise ConfigError(file, "controller.law", f"unknown law {cfg.controller.law!r} (known: {', '.join(sorted(LAWS))})")


def _check_law_options(controller: ControllerSection, file: str) -> dict[str, Any]:
    """``controller.law_options`` converted to the law's parameter types; the law is built once to check them.

    Raises:
        ConfigError: an option the law does not have, a value of the wrong type, or one the law rejects,
            naming ``controller.law_options.<option>``.
    """
    from tugswarm.configschema import convert
    from tugswarm.core.laws import law_options, make_law

    path = "controller.law_options"
    known = law_options(controller.law)
    for key in controller.law_options:
        if key not in known:
            raise ConfigError(file, f"{path}.{key}", f"law {controller.law!r} has no such option (known: {', '.join(sorted(known)) or 'none'})")
    options = {k: convert(v, known[k], f"{path}.{k}", file) for k, v in controller.law_options.items()}
    try:
        make_law(controller.law, **options)
    except (TypeError, ValueError) as err:
        key, sep, reason = str(err).partition(": ")
        if sep and key in options:
            raise ConfigError(file, f"{path}.{key}", reason) from None
        raise ConfigError(file, path, str(err)) from None
    return options


def _layer_tugs(raw: dict[str, Any], file: str) -> dict[str, Any]:
    defaults = raw.pop("tug_defaults", {})
    if not isinstance(defaults, dict):
        raise ConfigError(file, "tug_defaults", "must be a table")
    tugs = raw.get("tugs", [])
    if not isinstance(tugs, list):
        raise ConfigError(file, "tugs", "must be an array of tables ([[tugs]])")
    raw["tugs"] = [{**defaults, **tug} if isinstance(tug, dict) else tug for tug in tugs]
    return raw


def _resolve_addresses(cfg: FleetConfig) -> FleetConfig:
    tugs = tuple(
        tug if tug.mavlink else replace(tug, mavlink=f"udpout:{cfg.sitl.host}:{cfg.sitl.port(i)}")
        for i, tug in enumerate(cfg.tugs)
    )
    return replace(cfg, tugs=tugs)


def parse_config(raw: dict[str, Any], file: str = "<config>") -> FleetConfig:
    """Validate a parsed TOML document into a :class:`FleetConfig`.

    Raises:
        ConfigError: naming the file, the key path and the reason.
    """
    raw = _layer_tugs(dict(raw), file)
    raw.pop("source", None)
    cfg = build_section(FleetConfig, raw, "", file)
    cfg = replace(cfg, source=file)
    _check_fleet(cfg, file)
    cfg = replace(cfg, controller=replace(cfg.controller, law_options=_check_law_options(cfg.controller, file)))
    return _resolve_addresses(cfg)


def load_config(path: str | Path) -> FleetConfig:
    """Read and validate a fleet configuration file.

    Raises:
        ConfigError: the file is missing, is not TOML, or fails validation (the message names the key).
    """
    file = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(file, "", f"cannot read: {err.strerror or err}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(file, "", f"not valid TOML: {err}") from None
    return parse_config(raw, file)


def _parse_override_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(cfg: FleetConfig, overrides: list[str]) -> FleetConfig:
    """Apply ``section.key=value`` overrides (``field.k=0.3``) and re-validate.

    Raises:
        ConfigError: a malformed override or a value the schema rejects.
    """
    table = config_to_table(cfg)
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(cfg.source, item, "an override is written section.key=value")
        node: Any = table
        parts = key.strip().split(".")
        for part in parts[:-1]:
            if not isinstance(node, dict) or part not in node:
                raise ConfigError(cfg.source, key, f"no section {part!r}")
            node = node[part]
        node[parts[-1]] = _parse_override_value(value.strip())
    return parse_config(table, cfg.source)


def config_to_table(cfg: FleetConfig) -> dict[str, Any]:
    """The resolved configuration as plain TOML-able data (written into every run and log header)."""
    table = to_table(cfg)
    table.pop("source", None)
    return _drop_none(table)


def _drop_none(node: Any) -> Any:
    if isinstance(node, dict):
        return {k: _drop_none(v) for k, v in node.items() if v is not None}
    if isinstance(node, list):
        return [_drop_none(v) for v in node]
    return node
