"""`BridgeCore`: the pure barge bridge. Barge-tracker MAVLink events and ticks in, `BargePose` out.

The barge carries a pose tracker (an ArduPilot-style board with a GPS and a compass: HEARTBEAT type
11, never armed) that streams GLOBAL_POSITION_INT, GPS_RAW_INT and ATTITUDE. The bridge turns that
into the fleet's barge topic. Contract:

- Estimation reuses the tug's own-state EKF (`tugswarm.core.estimator.OwnEstimator`: constant
  velocity and turn rate, position + ground velocity from the fix, heading + yaw rate from the
  compass, Mahalanobis-gated) with the barge's slower process noise. No second EKF is written.
  The tracker's antenna is taken to be at the barge's origin (its centre of mass, the hull frame's
  origin); a lever arm is not modelled.
- Measurements only update the estimate and return ``[]``; a `Tick` publishes, at
  ``rates.barge_hz``, a `BargePose` predicted to the tick's time with the EKF's covariance, and a
  `TugStatus` (``tug_id = "barge"``) at ``rates.status_hz`` and whenever the state changes.
- Stale input stops publication: no tracker heartbeat for ``timeouts.link_s``, no accepted fix or
  no heading for ``timeouts.own_position_s``, or a receiver without a fix. A tug then sees the
  barge pose go stale after ``timeouts.barge_s`` and holds; the bridge's status says why.
- Counters as the tug's: ``dropped`` (undecodable MAVLink, counted by the shell's session),
  ``rejected`` (NaN/absurd values, gated jumps), ``stale`` (out-of-order measurements).

The status reuses the tug status payload (TugStatus v1) so operators read one format; its wire
phase means, for the bridge: CONNECTING = no tracker heartbeat, WAITING = linked but no estimate
yet, APPROACH = publishing, FAULT = input stale, not publishing (`BRIDGE_PHASE_NAMES`).

Deterministic: the outputs are a function of the config and the event sequence. Pure: no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tugswarm import __version__
from tugswarm.core import vehicle as vh
from tugswarm.core.commands import LogRecord
from tugswarm.core.estimator import EstimatorParams, OwnEstimator
from tugswarm.core.events import InputDropped, Tick
from tugswarm.core.frames import compass_to_yaw, geodetic_to_enu, wrap_pi
from tugswarm.core.health import Counters
from tugswarm.core.messages import BargePose, Health, Phase, TugStatus

__all__ = ["BridgeCore", "BridgeTuning", "BridgeOutput", "BRIDGE_ID", "BRIDGE_PHASE_NAMES", "barge_estimator_params"]

BRIDGE_ID = "barge"
"""The ``tug_id`` of the bridge's status payload (and its liveliness id)."""

BRIDGE_PHASE_NAMES = {
    Phase.CONNECTING: "connecting",
    Phase.WAITING: "waiting",
    Phase.APPROACH: "publishing",
    Phase.FAULT: "stale",
}
"""What the bridge's wire phase means, for status tables."""

BridgeOutput = BargePose | TugStatus | LogRecord
"""Everything `BridgeCore.handle` returns: the shell puts the first two on their keys, logs the third."""


@dataclass(frozen=True, slots=True, kw_only=True)
class BridgeTuning:
    """Knobs the fleet config does not carry (defaults are the tested ones)."""

    max_distance_m: float = 10_000.0
    """Fixes farther than this from the fleet origin are absurd [m]."""
    max_speed_mps: float = 10.0
    """Barge speeds above this are absurd [m/s]."""


def barge_estimator_params(base: EstimatorParams | None = None) -> EstimatorParams:
    """The own-state EKF's parameters retuned for a barge: it manoeuvres slowly, and its velocity matters.

    A tug adds the barge's velocity under it to its own command (control.py, feed-forward), so noise
    in the published barge velocity is approach-speed error at docking. On a SITL tracker log (a
    stationary barge, 2 cm GPS) the tug's tuning gave velocity errors of 2.3 / 7.4 cm/s (p50 / p99),
    these give 0.8 / 1.7 cm/s: acceleration noise 1e-4 m^2/s^3 (a 1.7 s smoothing time constant,
    ample for a barge), yaw acceleration 1e-4 rad^2/s^3, and the GPS ground velocity trusted at
    5 cm/s. The position error (2.5-4 cm, the receiver's bias walk) is the same either way.
    """
    from dataclasses import replace

    p = base or EstimatorParams()
    return replace(p, own_accel_psd=p.barge_accel_psd / 50.0, own_yaw_accel_psd=p.barge_yaw_accel_psd / 10.0,
                   gps_vel_std_mps=0.05)


def _due(t: float, next_t: float | None, period: float) -> tuple[bool, float | None]:
    if next_t is not None and t < next_t - 1e-9:
        return False, next_t
    nxt = t + period if next_t is None else next_t + period
    return True, (t + period if nxt <= t else nxt)


class BridgeCore:
    """The pure barge bridge (see the module doc).

    Args:
        config: the fleet config (`tugswarm.config.FleetConfig`).
        estimator: EKF parameters (default: `barge_estimator_params`).
    """

    def __init__(self, config, *, estimator: EstimatorParams | None = None, tuning: BridgeTuning | None = None) -> None:  # noqa: ANN001
        self.config = config
        self.tuning = tuning or BridgeTuning()
        self.own = OwnEstimator(estimator or barge_estimator_params())
        self.counters = Counters()
        self.phase = Phase.CONNECTING
        self.reason = "no tracker heartbeat yet"
        self.health = Health.LINK_LOST
        self.published = 0
        self._hb_t: float | None = None
        self._gps: vh.GpsRaw | None = None
        self._fix_t: float | None = None
        self._heading_t: float | None = None
        self._attitude_seen = False
        self._next: dict[str, float | None] = {"pose": None, "status": None}
        self._seq = {"pose": 0, "status": 0}
        self._t = -math.inf

    # ------------------------------------------------------------------ inbound
    def handle(self, event: object) -> list[BridgeOutput]:
        """Feed one event; only a `Tick` returns outputs."""
        if isinstance(event, Tick):
            return self._tick(event.t)
        if isinstance(event, vh.VehicleHeartbeat):
            self._hb_t = event.t if self._hb_t is None else max(self._hb_t, event.t)
        elif isinstance(event, vh.GlobalPosition):
            self._position(event)
        elif isinstance(event, vh.GpsRaw):
            self._gps = event
        elif isinstance(event, vh.Attitude):
            self._heading(event.t, compass_to_yaw(event.yaw_ned_rad), -event.yaw_rate_radps)
            self._attitude_seen = True
        elif isinstance(event, InputDropped):
            self.counters.add("dropped", f"{event.channel}:{event.reason}")
        return []

    def _heading(self, t: float, yaw_rad: float, yaw_rate_radps: float | None) -> None:
        if not math.isfinite(yaw_rad) or (yaw_rate_radps is not None and not math.isfinite(yaw_rate_radps)):
            self.counters.add("rejected", "heading:nan")
            return
        verdict = self.own.update_heading(t, yaw_rad, yaw_rate_radps)
        self.counters.add_verdict(verdict, "heading")
        if verdict.used:
            self._heading_t = t if self._heading_t is None else max(self._heading_t, t)

    def _position(self, ev: vh.GlobalPosition) -> None:
        if not (math.isfinite(ev.lat_deg) and math.isfinite(ev.lon_deg)):
            self.counters.add("rejected", "fix:nan")
            return
        x, y = geodetic_to_enu(ev.lat_deg, ev.lon_deg, self.config.origin)
        vx, vy = ev.vel_east_mps, ev.vel_north_mps
        if not all(math.isfinite(v) for v in (x, y, vx, vy)) or math.hypot(x, y) > self.tuning.max_distance_m \
                or math.hypot(vx, vy) > self.tuning.max_speed_mps:
            self.counters.add("rejected", "fix:absurd")
            return
        if self._gps is not None and not self._gps.has_fix:
            return  # the tracker's EKF dead-reckoning without GPS is not a fix
        h_acc = self._gps.h_acc_m if self._gps is not None else None
        verdict = self.own.update_fix(ev.t, np.array([x, y]), np.array([vx, vy]), h_acc)
        self.counters.add_verdict(verdict, "fix")
        if verdict.used:
            self._fix_t = ev.t if self._fix_t is None else max(self._fix_t, ev.t)
            if not self._attitude_seen and ev.heading_rad is not None:
                self._heading(ev.t, compass_to_yaw(ev.heading_rad), None)

    # ------------------------------------------------------------------ tick
    def _assess(self, t: float) -> tuple[Phase, Health, str]:
        timeouts = self.config.timeouts
        if self._hb_t is None:
            return Phase.CONNECTING, Health.LINK_LOST, "no tracker heartbeat yet"
        if t - self._hb_t > timeouts.link_s:
            return Phase.FAULT, Health.LINK_LOST, f"tracker link lost (no heartbeat for {t - self._hb_t:.1f} s)"
        gps = self._gps
        never = self.published == 0
        if self._fix_t is None:
            return Phase.WAITING, Health.NO_OWN_FIX, "no barge fix yet"
        lost = Phase.WAITING if never else Phase.FAULT
        if gps is not None and not gps.has_fix and t - gps.t <= timeouts.own_position_s:
            return lost, Health.NO_OWN_FIX, "tracker GPS has no fix"
        if t - self._fix_t > timeouts.own_position_s:
            gated = self.own.track is not None and self.own.track.rejects.get("fix", 0) > 0
            what = "barge fix rejected (jump)" if gated else "barge fix stale"
            return lost, Health.NO_OWN_FIX, f"{what} for {t - self._fix_t:.1f} s"
        if gps is not None and t - gps.t > timeouts.own_position_s:  # positions without a receiver report
            return lost, Health.NO_OWN_FIX, f"tracker GPS report stale for {t - gps.t:.1f} s"
        if self._heading_t is None or not self.own.heading_known:
            return Phase.WAITING, Health.ESTIMATOR, "no barge heading yet"
        if t - self._heading_t > timeouts.own_position_s:
            return Phase.FAULT, Health.ESTIMATOR, f"barge heading stale for {t - self._heading_t:.1f} s"
        return Phase.APPROACH, Health(0), f"publishing at {self.config.rates.barge_hz:g} Hz"

    def _tick(self, t: float) -> list[BridgeOutput]:
        if t < self._t:
            self.counters.add("stale", "tick:backwards")
            return []
        self._t = t
        out: list[BridgeOutput] = []
        phase, health, reason = self._assess(t)
        changed = phase is not self.phase
        if changed:
            out.append(LogRecord(t=t, kind="transition", text=f"{BRIDGE_PHASE_NAMES[self.phase]} -> {BRIDGE_PHASE_NAMES[phase]} ({reason})"))
        self.phase, self.health, self.reason = phase, health, reason
        rates = self.config.rates
        if phase is Phase.APPROACH:
            due, self._next["pose"] = _due(t, self._next["pose"], 1.0 / rates.barge_hz)
            pose = self._pose(t) if due else None
            if pose is not None:
                out.append(pose)
        else:
            self._next["pose"] = None
        due, self._next["status"] = _due(t, self._next["status"], 1.0 / rates.status_hz)
        if due or changed:
            self._seq["status"] = (self._seq["status"] + 1) % 2**32
            out.append(TugStatus(
                tug_id=BRIDGE_ID, seq=self._seq["status"], t=t, phase=phase, health=health,
                reason=reason.encode("utf-8")[:64].decode("utf-8", "ignore"),
                dropped=self.counters.total("dropped") % 2**32, rejected=self.counters.total("rejected") % 2**32,
                stale=self.counters.total("stale") % 2**32, version=__version__,
            ))
        return out

    def _pose(self, t: float) -> BargePose | None:
        track = self.own.track
        if track is None:
            return None
        x, P = track.predicted(t)
        values = (*x, P[0, 0], P[0, 1], P[1, 1], P[4, 4])
        if not all(math.isfinite(float(v)) for v in values):
            self.counters.add("rejected", "estimate:nan")
            return None
        self._seq["pose"] = (self._seq["pose"] + 1) % 2**32
        self.published += 1
        # Symmetric and PSD by construction (the track keeps P symmetric); the clip protects the
        # float32 wire from a round-off negative variance.
        return BargePose(
            seq=self._seq["pose"], t=t, x_m=float(x[0]), y_m=float(x[1]), yaw_rad=wrap_pi(float(x[4])),
            vx_mps=float(x[2]), vy_mps=float(x[3]), yaw_rate_radps=float(x[5]),
            cov_xx_m2=max(float(P[0, 0]), 0.0), cov_xy_m2=float(P[0, 1]), cov_yy_m2=max(float(P[1, 1]), 0.0),
            var_yaw_rad2=max(float(P[4, 4]), 0.0),
        )
