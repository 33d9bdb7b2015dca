"""The emulated autopilot's parameter table: ArduPilot names and units on the wire, SI inside.

One :class:`ParamTable` per vehicle holds what a ground station sees through the parameter protocol
(PARAM_REQUEST_LIST / READ / SET): ArduPilot names, ArduPilot units (degrees, percent, Hz) and
ArduPilot types (integers are sent *cast* to float, as ArduPilot does: capability PARAM_FLOAT, no
PARAM_UNION). The controllers never read the table directly: they read :class:`AutopilotParams`, a
frozen snapshot in SI units rebuilt whenever a parameter changes, so a ``param set`` takes effect on
the next control step as on a real Rover.

Defaults are Rover's (``Rover/Parameters.cpp``, ``AR_AttitudeControl.cpp``, ``AP_MotorsUGV.cpp``)
except where a 0.5-1 m tug needs different numbers; those are marked ``scaled`` with the Rover
default next to them. Parameters ArduPilot marks RebootRequired (frame, system id) are stored when set
but only take effect at the next boot, which in this emulator means the next SITL start.

Pure: no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

__all__ = [
    "AutopilotParams",
    "ParamSpec",
    "ParamTable",
    "SetResult",
    "STREAM_PARAMS",
    "MAV_PARAM_TYPE_INT8",
    "MAV_PARAM_TYPE_INT16",
    "MAV_PARAM_TYPE_INT32",
    "MAV_PARAM_TYPE_REAL32",
]

MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9

_INT_RANGE = {
    MAV_PARAM_TYPE_INT8: (-128, 127),
    MAV_PARAM_TYPE_INT16: (-32768, 32767),
    MAV_PARAM_TYPE_INT32: (-(2**31), 2**31 - 1),
}

_DEG = math.pi / 180.0


@dataclass(frozen=True, slots=True)
class AutopilotParams:
    """Everything the emulated Rover's control code reads, in SI units (radians, m/s, fractions)."""

    sysid: int = 1
    """SYSID_THISMAV: MAVLink system id (RebootRequired). 4.7-dev renames it MAV_SYSID."""
    gcs_sysid: int = 255
    """SYSID_MYGCS: the ground station's system id (only for MAV_OPTIONS enforcement, not emulated)."""
    frame_class: int = 2
    """FRAME_CLASS: 2 = boat (Rover default 1 = rover). Decides HEARTBEAT.type 11 and boat loiter."""
    initial_mode: int = 4
    """INITIAL_MODE: mode after INITIALISING. scaled: Rover default 0 (MANUAL); HOLD here (no RC)."""
    arming_check: int = 1
    """ARMING_CHECK: bitmask, 0 skips the pre-arm checks."""
    wp_speed_mps: float = 0.5
    """WP_SPEED: guided/auto speed and the clip of velocity setpoints. scaled: Rover 2.0 m/s."""
    wp_radius_m: float = 0.5
    """WP_RADIUS: waypoint reached radius. scaled: Rover 2.0 m."""
    pivot_angle_rad: float = 60.0 * _DEG
    """WP_PIVOT_ANGLE (deg on the wire): heading error above which a waypoint leg pivots in place."""
    pivot_rate_rad_s: float = 60.0 * _DEG
    """WP_PIVOT_RATE (deg/s on the wire): turn rate of a pivot."""
    loit_radius_m: float = 0.3
    """LOIT_RADIUS: inside it a loitering boat lets its speed decay to zero. scaled: Rover 2.0 m."""
    loit_type: int = 0
    """LOIT_TYPE: 0 = reverse toward a target behind, 1 = always forward, 2 = always reverse."""
    loit_speed_gain: float = 0.5
    """LOIT_SPEED_GAIN: distance outside the radius to desired speed [1/s]."""
    cruise_speed_mps: float = 0.5
    """CRUISE_SPEED: speed reached at CRUISE_THROTTLE (feed-forward of the speed loop). scaled."""
    cruise_throttle: float = 0.21
    """CRUISE_THROTTLE (percent on the wire): throttle that gives CRUISE_SPEED. Tuned: the SITL tug's
    drag at 0.5 m/s is 21 % of its bollard thrust (Rover default 50 % for 5 m/s is a car's number)."""
    speed_max_mps: float = 0.0
    """SPEED_MAX: 0 = estimate from cruise speed/throttle (only used by pilot-input modes)."""
    guid_options: int = 0
    """GUID_OPTIONS: stored; bit 6 (S-curves) has no effect here."""
    str_ang_p: float = 2.0
    """ATC_STR_ANG_P: heading error [rad] to desired turn rate [rad/s]."""
    str_rat_ff: float = 1.0
    """ATC_STR_RAT_FF: turn-rate feed-forward [steering per rad/s]. Tuned per Rover's tuning guide
    (about 1 / turn rate at full steering; the SITL tug pivots at 0.6-0.76 rad/s). Rover default 0.2."""
    str_rat_p: float = 0.2
    """ATC_STR_RAT_P."""
    str_rat_i: float = 0.2
    """ATC_STR_RAT_I."""
    str_rat_d: float = 0.0
    """ATC_STR_RAT_D."""
    str_rat_imax: float = 1.0
    """ATC_STR_RAT_IMAX."""
    str_rat_fltt_hz: float = 0.0
    """ATC_STR_RAT_FLTT: target filter (0 = off)."""
    str_rat_flte_hz: float = 10.0
    """ATC_STR_RAT_FLTE: error filter (the old ATC_STR_RAT_FILT)."""
    str_rat_fltd_hz: float = 0.0
    """ATC_STR_RAT_FLTD: derivative filter (0 = off)."""
    str_rat_max_rad_s: float = 40.0 * _DEG
    """ATC_STR_RAT_MAX (deg/s on the wire): turn-rate limit, 0 = none. Tuned to what the tug can turn
    (35-43 deg/s); Rover default 120."""
    str_acc_max_rad_s2: float = 120.0 * _DEG
    """ATC_STR_ACC_MAX (deg/s/s on the wire): turn acceleration limit, 0 = none."""
    turn_max_g: float = 0.6
    """ATC_TURN_MAX_G: lateral acceleration limit [g]; turn rate <= g*TURN_MAX_G / max(|v|, 1 m/s)."""
    speed_p: float = 0.2
    """ATC_SPEED_P."""
    speed_i: float = 0.2
    """ATC_SPEED_I."""
    speed_d: float = 0.0
    """ATC_SPEED_D."""
    speed_ff: float = 0.0
    """ATC_SPEED_FF."""
    speed_imax: float = 1.0
    """ATC_SPEED_IMAX."""
    speed_fltt_hz: float = 0.0
    """ATC_SPEED_FLTT."""
    speed_flte_hz: float = 10.0
    """ATC_SPEED_FLTE (the old ATC_SPEED_FILT)."""
    speed_fltd_hz: float = 0.0
    """ATC_SPEED_FLTD."""
    accel_max_mps2: float = 1.0
    """ATC_ACCEL_MAX: desired-speed slew limit, 0 = none."""
    decel_max_mps2: float = 0.0
    """ATC_DECEL_MAX: 0 = same as ATC_ACCEL_MAX."""
    brake: int = 1
    """ATC_BRAKE: 1 allows reverse output to slow down."""
    stop_speed_mps: float = 0.05
    """ATC_STOP_SPEED: below it a stopping boat cuts the motors. scaled: Rover 0.1 m/s."""
    thst_asym: float = 1.8
    """MOT_THST_ASYM: forward/reverse thrust ratio the mixer compensates (>= 1). Tuned: the SITL tug's
    propellers give 119.7/66.7 = 1.8 times more thrust ahead than astern. Rover default 1.0."""
    str_thr_mix: float = 0.5
    """MOT_STR_THR_MIX: > 0.5 favours steering on saturation."""
    slew_rate_per_s: float = 1.0
    """MOT_SLEWRATE (percent/s on the wire): throttle slew limit, 0 = none."""
    thr_max: float = 1.0
    """MOT_THR_MAX (percent on the wire)."""
    thr_min: float = 0.0
    """MOT_THR_MIN (percent on the wire): dead-band compensation."""
    thst_expo: float = 0.0
    """MOT_THST_EXPO: thrust curve, 0 = linear."""
    fs_action: int = 2
    """FS_ACTION: stored only (no RC/GCS failsafe is emulated)."""
    fs_timeout_s: float = 1.5
    """FS_TIMEOUT: stored only."""
    fs_gcs_enable: int = 0
    """FS_GCS_ENABLE: stored only (Rover default 0 = disabled)."""


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One ArduPilot parameter: its name, wire type and where it lands."""

    name: str
    mav_type: int
    field: str | None
    """The AutopilotParams field (None: a stream rate or a stored-only value kept in the table)."""
    scale: float = 1.0
    """SI value = wire value * scale (degrees to radians, percent to fraction)."""
    default: float | None = None
    """Wire default for parameters without a field."""
    reboot: bool = False
    """RebootRequired: stored when set, applied at the next boot."""


STREAM_PARAMS = (
    "SR0_RAW_SENS", "SR0_EXT_STAT", "SR0_RC_CHAN", "SR0_RAW_CTRL", "SR0_POSITION",
    "SR0_EXTRA1", "SR0_EXTRA2", "SR0_EXTRA3", "SR0_PARAMS", "SR0_ADSB",
)
"""Stream-group rates [Hz] of the one emulated channel (4.7-dev names them MAV1_*); Rover: 1 Hz each."""

_F, _I8, _I16, _I32 = MAV_PARAM_TYPE_REAL32, MAV_PARAM_TYPE_INT8, MAV_PARAM_TYPE_INT16, MAV_PARAM_TYPE_INT32

_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("FORMAT_VERSION", _I16, None, default=16),
    ParamSpec("SYSID_THISMAV", _I16, "sysid", reboot=True),
    ParamSpec("SYSID_MYGCS", _I16, "gcs_sysid"),
    ParamSpec("FRAME_CLASS", _I8, "frame_class", reboot=True),
    ParamSpec("FRAME_TYPE", _I8, None, default=0, reboot=True),
    ParamSpec("INITIAL_MODE", _I8, "initial_mode"),
    ParamSpec("MODE_CH", _I8, None, default=8),
    *(ParamSpec(f"MODE{i}", _I8, None, default=d) for i, d in enumerate((0, 0, 15, 15, 4, 0), start=1)),
    ParamSpec("ARMING_CHECK", _I32, "arming_check"),
    ParamSpec("ARMING_REQUIRE", _I8, None, default=1),
    ParamSpec("WP_SPEED", _F, "wp_speed_mps"),
    ParamSpec("WP_RADIUS", _F, "wp_radius_m"),
    ParamSpec("WP_PIVOT_ANGLE", _I16, "pivot_angle_rad", scale=_DEG),
    ParamSpec("WP_PIVOT_RATE", _I16, "pivot_rate_rad_s", scale=_DEG),
    ParamSpec("LOIT_RADIUS", _F, "loit_radius_m"),
    ParamSpec("LOIT_TYPE", _I8, "loit_type"),
    ParamSpec("LOIT_SPEED_GAIN", _F, "loit_speed_gain"),
    ParamSpec("CRUISE_SPEED", _F, "cruise_speed_mps"),
    ParamSpec("CRUISE_THROTTLE", _I8, "cruise_throttle", scale=0.01),
    ParamSpec("SPEED_MAX", _F, "speed_max_mps"),
    ParamSpec("GUID_OPTIONS", _I32, "guid_options"),
    ParamSpec("ATC_STR_ANG_P", _F, "str_ang_p"),
    ParamSpec("ATC_STR_RAT_FF", _F, "str_rat_ff"),
    ParamSpec("ATC_STR_RAT_P", _F, "str_rat_p"),
    ParamSpec("ATC_STR_RAT_I", _F, "str_rat_i"),
    ParamSpec("ATC_STR_RAT_D", _F, "str_rat_d"),
    ParamSpec("ATC_STR_RAT_IMAX", _F, "str_rat_imax"),
    ParamSpec("ATC_STR_RAT_FLTT", _F, "str_rat_fltt_hz"),
    ParamSpec("ATC_STR_RAT_FLTE", _F, "str_rat_flte_hz"),
    ParamSpec("ATC_STR_RAT_FLTD", _F, "str_rat_fltd_hz"),
    ParamSpec("ATC_STR_RAT_MAX", _F, "str_rat_max_rad_s", scale=_DEG),
    ParamSpec("ATC_STR_ACC_MAX", _F, "str_acc_max_rad_s2", scale=_DEG),
    ParamSpec("ATC_TURN_MAX_G", _F, "turn_max_g"),
    ParamSpec("ATC_SPEED_P", _F, "speed_p"),
    ParamSpec("ATC_SPEED_I", _F, "speed_i"),
    ParamSpec("ATC_SPEED_D", _F, "speed_d"),
    ParamSpec("ATC_SPEED_FF", _F, "speed_ff"),
    ParamSpec("ATC_SPEED_IMAX", _F, "speed_imax"),
    ParamSpec("ATC_SPEED_FLTT", _F, "speed_fltt_hz"),
    ParamSpec("ATC_SPEED_FLTE", _F, "speed_flte_hz"),
    ParamSpec("ATC_SPEED_FLTD", _F, "speed_fltd_hz"),
    ParamSpec("ATC_ACCEL_MAX", _F, "accel_max_mps2"),
    ParamSpec("ATC_DECEL_MAX", _F, "decel_max_mps2"),
    ParamSpec("ATC_BRAKE", _I8, "brake"),
    ParamSpec("ATC_STOP_SPEED", _F, "stop_speed_mps"),
    ParamSpec("MOT_THST_ASYM", _F, "thst_asym"),
    ParamSpec("MOT_STR_THR_MIX", _F, "str_thr_mix"),
    ParamSpec("MOT_SLEWRATE", _I16, "slew_rate_per_s", scale=0.01),
    ParamSpec("MOT_THR_MAX", _I8, "thr_max", scale=0.01),
    ParamSpec("MOT_THR_MIN", _I8, "thr_min", scale=0.01),
    ParamSpec("MOT_THST_EXPO", _F, "thst_expo"),
    ParamSpec("FS_ACTION", _I8, "fs_action"),
    ParamSpec("FS_TIMEOUT", _F, "fs_timeout_s"),
    ParamSpec("FS_GCS_ENABLE", _I8, "fs_gcs_enable"),
    # Skid steering outputs: ThrottleLeft (73) on SERVO1, ThrottleRight (74) on SERVO3 (Rover's layout).
    ParamSpec("SERVO1_FUNCTION", _I16, None, default=73, reboot=True),
    ParamSpec("SERVO3_FUNCTION", _I16, None, default=74, reboot=True),
    *(ParamSpec(name, _I16, None, default=10 if name == "SR0_PARAMS" else 1) for name in STREAM_PARAMS),
)


@dataclass(frozen=True, slots=True)
class SetResult:
    """Outcome of a PARAM_SET: ``accepted`` False means ignored without a reply (unknown name, NaN)."""

    accepted: bool
    name: str = ""
    value: float = 0.0
    mav_type: int = MAV_PARAM_TYPE_REAL32


class ParamTable:
    """The vehicle's parameters in ArduPilot order, names and units; see the module docstring.

    Args:
        params: initial values in SI (e.g. from the fleet config); their wire values become the
            table's values and boot values.
        overrides: ``(NAME, wire value)`` pairs applied after ``params`` (a ``.parm``-style list).

    Raises:
        ValueError: an override names an unknown parameter or is not finite.
    """

    def __init__(self, params: AutopilotParams | None = None, overrides: tuple[tuple[str, float], ...] = ()) -> None:
        base = params or AutopilotParams()
        self._specs = _SPECS
        self._index = {spec.name: i for i, spec in enumerate(self._specs)}
        self._values = [self._wire_default(spec, base) for spec in self._specs]
        for name, value in overrides:
            if name not in self._index:
                raise ValueError(f"{name}: unknown parameter")
            if not math.isfinite(value):
                raise ValueError(f"{name}: value must be finite, got {value}")
            i = self._index[name]
            self._values[i] = self._coerce(self._specs[i].mav_type, float(value))
        self._boot_values = list(self._values)
        self.version = 0
        """Incremented on every accepted change (the snapshot cache key)."""
        self._cache: tuple[int, AutopilotParams] | None = None

    @staticmethod
    def _wire_default(spec: ParamSpec, base: AutopilotParams) -> float:
        if spec.field is None:
            return float(spec.default or 0.0)
        return ParamTable._coerce(spec.mav_type, float(getattr(base, spec.field)) / spec.scale)

    @staticmethod
    def _coerce(mav_type: int, value: float) -> float:
        if mav_type in _INT_RANGE:
            lo, hi = _INT_RANGE[mav_type]
            return float(min(max(round(value), lo), hi))
        return value

    def __len__(self) -> int:
        return len(self._specs)

    def index_of(self, name: str) -> int | None:
        """The parameter's index, or None for an unknown name."""
        return self._index.get(name)

    def entry(self, index: int) -> tuple[str, float, int]:
        """``(name, wire value, MAV_PARAM_TYPE)`` of parameter ``index``.

        Raises:
            IndexError: no parameter with that index.
        """
        if not 0 <= index < len(self._specs):
            raise IndexError(index)
        spec = self._specs[index]
        return spec.name, self._values[index], spec.mav_type

    def get(self, name: str) -> float:
        """Wire value of ``name``.

        Raises:
            KeyError: unknown parameter.
        """
        return self._values[self._index[name]]

    def set(self, name: str, value: float) -> SetResult:
        """Store a new wire value the way ArduPilot's PARAM_SET does.

        Unknown names, NaN and infinities are ignored (no reply); integers are rounded and clamped to
        their type's range.
        """
        i = self._index.get(name)
        if i is None or not math.isfinite(value):
            return SetResult(accepted=False)
        spec = self._specs[i]
        stored = self._coerce(spec.mav_type, float(value))
        if stored != self._values[i]:
            self._values[i] = stored
            self.version += 1
        return SetResult(accepted=True, name=name, value=stored, mav_type=spec.mav_type)

    def autopilot_params(self) -> AutopilotParams:
        """The current SI snapshot (reboot-required parameters keep their boot values)."""
        if self._cache is not None and self._cache[0] == self.version:
            return self._cache[1]
        changes: dict[str, float | int] = {}
        kinds = {f.name: f.type for f in fields(AutopilotParams)}
        for i, spec in enumerate(self._specs):
            if spec.field is None:
                continue
            wire = self._boot_values[i] if spec.reboot else self._values[i]
            si = wire * spec.scale
            changes[spec.field] = int(si) if kinds[spec.field] in ("int", int) else si
        snapshot = replace(AutopilotParams(), **changes)
        self._cache = (self.version, snapshot)
        return snapshot

    def stream_rate_hz(self, name: str) -> float:
        """A stream group's rate from its ``SR0_*`` parameter (clamped at 0)."""
        return max(self.get(name), 0.0)
