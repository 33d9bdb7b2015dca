"""The fleet's zenoh messages as plain values: what tugs, the barge bridge, the launcher and the SITL say.

`tugswarm.codec.payloads` turns them into compact versioned bytes and back; the core builds and reads
them without knowing the wire format. Every value validates on construction, so an invalid message
cannot exist (a decoder that meets bad bytes raises `tugswarm.codec.errors.DecodeError` instead).

Frames and units: positions and velocities are in the world frame (ENU at the fleet origin, x east,
y north) in metres and m/s; yaw is counter-clockwise from +x in radians; covariances in m^2 / rad^2.
``t`` is the publisher's fleet time in seconds (monotonic on one machine, sim time under a sim clock).

Tug ids: short ASCII strings, 1..16 letters, digits, ``-`` or ``_`` (the same rule as the config's
``tugs[].id``). Strings rather than integers because they appear in zenoh keys and logs, where
``tug3`` reads better than 3, and 16 bytes keep a fixed payload layout.

Pure: no I/O (tests/test_architecture.py).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from enum import IntEnum, IntFlag
from functools import lru_cache

__all__ = [
    "TUG_ID_MAX_BYTES",
    "MAX_ABS_POSITION_M",
    "MAX_SPEED_MPS",
    "check_tug_id",
    "Phase",
    "Health",
    "FleetCommandKind",
    "TugState",
    "TugStatus",
    "BargePose",
    "FleetCommand",
    "SimClock",
    "TruthTug",
    "SitlTruth",
    "Message",
]

TUG_ID_MAX_BYTES = 16
MAX_ABS_POSITION_M = 1.0e6
"""Positions farther than this from the fleet origin are absurd (1000 km)."""
MAX_SPEED_MPS = 100.0
"""Speeds above this are absurd for anything that floats."""
_U32 = 2**32


class Phase(IntEnum):
    """A tug's phase as reported on the wire (the core's state machine maps onto these)."""

    CONNECTING = 0
    WAITING = 1
    APPROACH = 2
    ATTACHED = 3
    HOLD = 4
    FAULT = 5
    OVERRIDDEN = 6
    """A human changed the autopilot's mode; the daemon has stopped commanding."""


class Health(IntFlag):
    """What is wrong with a tug right now (0 = nothing)."""

    LINK_LOST = 1
    NO_OWN_FIX = 2
    BARGE_STALE = 4
    NEIGHBOUR_STALE = 8
    OVERRIDDEN = 16
    ESTIMATOR = 32
    VEHICLE_FAILSAFE = 64


class FleetCommandKind(IntEnum):
    """Operator / launcher commands on ``tugswarm/<fleet>/cmd``."""

    START = 1
    HOLD = 2
    RESUME = 3
    ABORT = 4


_ID = re.compile(r"[A-Za-z0-9_-]{1,16}")


@lru_cache(maxsize=4096)  # a fleet repeats the same few ids at every message
def _valid_id(value: str) -> bool:
    return _ID.fullmatch(value) is not None


def check_tug_id(name: str, value: str) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is 1-16 ASCII letters, digits, ``-``, ``_``."""
    if not (isinstance(value, str) and _valid_id(value)):
        raise ValueError(f"{name}: must be 1-16 ASCII letters, digits, '-' or '_', got {value!r}")


def _finite(owner: object, *names: str) -> None:
    for name in names:
        value = getattr(owner, name)
        if not math.isfinite(value):
            raise ValueError(f"{name}: must be finite, got {value!r}")


def _positions(owner: object, *names: str) -> None:
    for name in names:
        value = getattr(owner, name)
        if not (math.isfinite(value) and abs(value) <= MAX_ABS_POSITION_M):
            raise ValueError(f"{name}: must be a finite position within {MAX_ABS_POSITION_M:g} m, got {value!r}")


def _velocity(owner: object, vx: str, vy: str) -> None:
    _finite(owner, vx, vy)
    if math.hypot(getattr(owner, vx), getattr(owner, vy)) > MAX_SPEED_MPS:
        raise ValueError(f"{vx}, {vy}: speed must be <= {MAX_SPEED_MPS:g} m/s")


def _covariance(owner: object, xx: str, xy: str, yy: str) -> None:
    _finite(owner, xx, xy, yy)
    a, b, c = getattr(owner, xx), getattr(owner, xy), getattr(owner, yy)
    # Positive semi-definite, with slack for float32 rounding on the wire.
    if a < 0 or c < 0 or b * b > a * c * (1 + 1e-5) + 1e-12:
        raise ValueError(f"{xx}, {xy}, {yy}: not a covariance (PSD) matrix: {a!r}, {b!r}, {c!r}")


def _fast_ok(t: float, yaw: float, x: float, y: float, vx: float, vy: float, xx: float, xy: float, yy: float) -> bool:
    """All of the checks below at once, True when everything is fine (no detail on failure)."""
    return (
        math.isfinite(t + yaw)
        and abs(x) <= MAX_ABS_POSITION_M
        and abs(y) <= MAX_ABS_POSITION_M
        and vx * vx + vy * vy <= MAX_SPEED_MPS * MAX_SPEED_MPS
        and 0.0 <= xx < math.inf
        and 0.0 <= yy < math.inf
        and xy * xy <= xx * yy * (1 + 1e-5) + 1e-12
    )


def _u32(owner: object, *names: str) -> None:
    for name in names:
        value = getattr(owner, name)
        if not 0 <= value < _U32:
            raise ValueError(f"{name}: must be a uint32, got {value!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class TugState:
    """``tugswarm/<fleet>/tug/<id>/state``: a tug's estimate, published at the state rate."""

    tug_id: str
    seq: int
    """Per-publisher counter (uint32, wraps); detects loss, duplicates and reordering."""
    t: float
    """Time of the estimate [s] (fleet time)."""
    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float
    cov_xx_m2: float
    cov_xy_m2: float
    cov_yy_m2: float
    """Position covariance [m^2]."""
    yaw_rad: float
    """Heading as world yaw [rad], CCW from +x (east)."""
    phase: Phase
    attached: bool
    relay_ccw_m: float | None = None
    """The ``capture`` law's relay (docs/capture.md §2 L): the arc coordinate [m] (counter-clockwise from the
    hull's vertex 0, barge frame) of the nearest free landing point counter-clockwise of this tug that it
    verifies from its own view, announced while it is attached; None: nothing announced."""
    relay_cw_m: float | None = None
    """The same, clockwise of this tug."""
    hint_ccw_m: float | None = None
    """The relay's gap hint (docs/capture.md §2 L *Hints*): when this attached tug verifies no free point
    counter-clockwise of it (``relay_ccw_m`` None), the arc coordinate [m] of the nearest one that an attached
    neighbour beyond it announced or hinted on that side; None: no hint."""
    hint_cw_m: float | None = None
    """The same, clockwise of this tug."""

    def __post_init__(self) -> None:
        check_tug_id("tug_id", self.tug_id)
        object.__setattr__(self, "phase", Phase(self.phase))
        for name in ("relay_ccw_m", "relay_cw_m", "hint_ccw_m", "hint_cw_m"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and 0.0 <= value <= MAX_ABS_POSITION_M):
                raise ValueError(f"{name}: must be None or a finite arc coordinate in [0, {MAX_ABS_POSITION_M:g}] m, got {value!r}")
        for side in ("ccw", "cw"):
            if getattr(self, f"relay_{side}_m") is not None and getattr(self, f"hint_{side}_m") is not None:
                raise ValueError(f"hint_{side}_m: must be None when relay_{side}_m is set (a hint stands in for a "
                                 f"verified point), got {getattr(self, f'hint_{side}_m')!r}")
        # Fast path for the common case (every neighbour, every tick); the named checks below only
        # run to say what is wrong. NaN fails every comparison, so it takes the slow path too.
        if not (_fast_ok(self.t, self.yaw_rad, self.x_m, self.y_m, self.vx_mps, self.vy_mps,
                         self.cov_xx_m2, self.cov_xy_m2, self.cov_yy_m2) and 0 <= self.seq < _U32):
            _u32(self, "seq")
            _finite(self, "t", "yaw_rad")
            _positions(self, "x_m", "y_m")
            _velocity(self, "vx_mps", "vy_mps")
            _covariance(self, "cov_xx_m2", "cov_xy_m2", "cov_yy_m2")


@dataclass(frozen=True, slots=True, kw_only=True)
class TugStatus:
    """``tugswarm/<fleet>/tug/<id>/status``: phase, health and counters, for operators (about 1 Hz)."""

    tug_id: str
    seq: int
    t: float
    phase: Phase
    health: Health
    reason: str
    """Why the tug is in this phase, for humans (UTF-8, <= 64 bytes), e.g. ``"barge pose stale"``."""
    dropped: int
    """Inputs dropped (bad MAVLink frames, undecodable payloads...) since start."""
    rejected: int
    """Inputs rejected by validation or gating since start."""
    stale: int
    """Inputs that arrived too late to be used since start."""
    version: str
    """Software version of the daemon (ASCII, <= 32 bytes)."""

    def __post_init__(self) -> None:
        check_tug_id("tug_id", self.tug_id)
        _u32(self, "seq", "dropped", "rejected", "stale")
        _finite(self, "t")
        object.__setattr__(self, "phase", Phase(self.phase))
        object.__setattr__(self, "health", Health(self.health))
        if len(self.reason.encode("utf-8")) > 64:
            raise ValueError(f"reason: must be <= 64 UTF-8 bytes, got {self.reason!r}")
        if not self.version.isascii() or len(self.version) > 32:
            raise ValueError(f"version: must be <= 32 ASCII characters, got {self.version!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class BargePose:
    """``tugswarm/<fleet>/barge/pose``: the barge bridge's estimate of the barge."""

    seq: int
    t: float
    x_m: float
    y_m: float
    yaw_rad: float
    """Barge body +x axis as world yaw [rad]."""
    vx_mps: float
    vy_mps: float
    yaw_rate_radps: float
    cov_xx_m2: float
    cov_xy_m2: float
    cov_yy_m2: float
    var_yaw_rad2: float

    def __post_init__(self) -> None:
        if not (_fast_ok(self.t + self.yaw_rate_radps, self.yaw_rad, self.x_m, self.y_m, self.vx_mps, self.vy_mps,
                         self.cov_xx_m2, self.cov_xy_m2, self.cov_yy_m2)
                and 0 <= self.seq < _U32 and 0 <= self.var_yaw_rad2 < math.inf):
            _u32(self, "seq")
            _finite(self, "t", "yaw_rad", "yaw_rate_radps", "var_yaw_rad2")
            _positions(self, "x_m", "y_m")
            _velocity(self, "vx_mps", "vy_mps")
            _covariance(self, "cov_xx_m2", "cov_xy_m2", "cov_yy_m2")
            if self.var_yaw_rad2 < 0:
                raise ValueError(f"var_yaw_rad2: must be >= 0, got {self.var_yaw_rad2!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class FleetCommand:
    """``tugswarm/<fleet>/cmd``: start / hold / resume / abort, for the whole fleet or one tug."""

    kind: FleetCommandKind
    seq: int
    """Per-issuer counter; a tug acts on each (issuer, seq) once."""
    t: float
    issuer: str
    """Who sent it (an id with the tug-id rules: ``launcher``, ``op1``...)."""
    target: str = ""
    """A tug id, or ``""`` for every tug."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", FleetCommandKind(self.kind))
        _u32(self, "seq")
        _finite(self, "t")
        check_tug_id("issuer", self.issuer)
        if self.target:
            check_tug_id("target", self.target)


@dataclass(frozen=True, slots=True, kw_only=True)
class SimClock:
    """``tugswarm/<fleet>/clock``: sim time, published by the SITL when the fleet runs on sim time."""

    seq: int
    sim_time_s: float
    """Simulated time now [s]."""
    speed_factor: float
    """Sim seconds per wall second (0 = paused, 1 = real time, 5 = five times faster)."""

    def __post_init__(self) -> None:
        _u32(self, "seq")
        _finite(self, "sim_time_s", "speed_factor")
        if not 0.0 <= self.speed_factor <= 1000.0:
            raise ValueError(f"speed_factor: must be in [0, 1000], got {self.speed_factor!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class TruthTug:
    """One tug's ground truth in `SitlTruth`."""

    tug_id: str
    x_m: float
    y_m: float
    yaw_rad: float
    vx_mps: float
    vy_mps: float
    attached: bool

    def __post_init__(self) -> None:
        check_tug_id("tug_id", self.tug_id)
        _positions(self, "x_m", "y_m")
        _finite(self, "yaw_rad")
        _velocity(self, "vx_mps", "vy_mps")


@dataclass(frozen=True, slots=True, kw_only=True)
class SitlTruth:
    """``tugswarm/<fleet>/sitl/truth``: the simulator's ground truth summary, for live status only."""

    seq: int
    t: float
    """Sim time [s]."""
    barge_x_m: float
    barge_y_m: float
    barge_yaw_rad: float
    barge_vx_mps: float
    barge_vy_mps: float
    barge_yaw_rate_radps: float
    incidents: int
    """Collision incidents recorded so far."""
    tugs: tuple[TruthTug, ...]
    """At most 1000 tugs."""

    def __post_init__(self) -> None:
        _u32(self, "seq", "incidents")
        _finite(self, "t", "barge_yaw_rad", "barge_yaw_rate_radps")
        _positions(self, "barge_x_m", "barge_y_m")
        _velocity(self, "barge_vx_mps", "barge_vy_mps")
        object.__setattr__(self, "tugs", tuple(self.tugs))
        if len(self.tugs) > 1000 or not all(isinstance(x, TruthTug) for x in self.tugs):
            raise ValueError("tugs: must be at most 1000 TruthTug values")


Message = TugState | TugStatus | BargePose | FleetCommand | SimClock | SitlTruth
"""Everything `tugswarm.codec.payloads.encode` accepts."""
