"""`TugCore`: the pure tug. Timestamped events in, commands out; the only place the parts meet.

``TugCore(config, tug_id).handle(event) -> list[Command]``. Contract:

- Measurements (vehicle events, zenoh payloads) only update estimates and bookkeeping; they return
  ``[]``. Only a `Tick` predicts, checks staleness, runs the state machine (modes.py), evaluates the
  control (control.py) and emits commands, each output at its configured rate.
- The vehicle is armed and put in GUIDED only after the fleet's start command. Once a human changes
  the mode (or disarms) while we command, the core is OVERRIDDEN: it sends no vehicle command ever
  again (it still publishes its state, so the others keep avoiding it).
- Own position, barge pose or autopilot link going stale, or a neighbour going silent while it was
  within the field's range, stops the approach: a zero-speed setpoint, then HOLD mode, and the
  status says why. Every setpoint is checked (finite, within the speed limit) before it is built;
  an invalid one is a fault, never a command.
- Deterministic: the outputs are a function of the config and the event sequence only (no clock,
  no randomness, no set or dict-order dependence: iteration is by sorted id or fixed order), so
  replay reproduces them exactly.

Raises: `handle` raises nothing for any valid event value; an exception is a bug (the shell stops
commanding and the autopilot's 3 s timeout takes over).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tugswarm import __version__
from tugswarm.core import vehicle as vh
from tugswarm.core.commands import Command, LogRecord, Publish, PublishKind
from tugswarm.core.control import ControlOutput, ControlParams, body_frame, compute
from tugswarm.core.estimator import BargeEstimate, BargeEstimator, EstimatorParams, OwnEstimator
from tugswarm.core.events import Event, InputDropped, Liveliness, Received, Tick
from tugswarm.core.frames import compass_to_yaw, geodetic_to_enu, yaw_to_compass
from tugswarm.core.health import Condition, Counters, Health, assess, waiting_reason
from tugswarm.core.messages import BargePose, FleetCommand, FleetCommandKind, TugState, TugStatus
from tugswarm.core.messages import Phase as WirePhase
from tugswarm.core.modes import CONTROLLING, Phase, Trigger, step
from tugswarm.core.neighbours import Admission, NeighbourParams, NeighbourTable

__all__ = ["CoreTuning", "TugCore"]

_M = vh.RoverMode


@dataclass(frozen=True, slots=True, kw_only=True)
class CoreTuning:
    """Knobs of the core that the fleet config does not carry (defaults are the tested ones)."""

    release_margin_m: float = 0.1
    """Hysteresis: attached by tolerance is left only beyond capture_tolerance + this [m]."""
    attach_report_s: float = 2.0
    """An attachment report older than this no longer counts (the sensor sends at 2 Hz) [s]."""
    command_retry_s: float = 2.0
    """A mode/arm request not reflected in the heartbeat is repeated after this [s]."""
    mode_confirm_s: float = 5.0
    """Modes we requested this recently are ours when the heartbeat shows them (not a human's) [s]; the mode
    we requested last is ours at any age."""
    max_distance_m: float = 10_000.0
    """Own, barge and neighbour positions farther than this from the fleet origin are absurd [m]."""
    max_speed_mps: float = 20.0
    """Measured speeds above this are absurd [m/s]."""
    max_clock_skew_s: float = 0.5
    """Zenoh messages stamped further in our future than this are refused [s]."""


def _due(t: float, next_t: float | None, period: float) -> tuple[bool, float | None]:
    if next_t is not None and t < next_t - 1e-9:
        return False, next_t
    nxt = t + period if next_t is None else next_t + period
    return True, (t + period if nxt <= t else nxt)


class TugCore:
    """The pure core of one tug daemon (see the module doc for the contract)."""

    def __init__(self, config, tug_id: str, *, estimator: EstimatorParams | None = None, tuning: CoreTuning | None = None) -> None:  # noqa: ANN001 (FleetConfig: config.py imports the core)
        config.tug(tug_id)  # raises ConfigError naming the known ids
        self.tug_id = tug_id
        self.config = config
        self.tuning = tuning or CoreTuning()
        self.hull, self.field = config.hull, config.field
        law = config.controller.build_law()
        identify = getattr(law, "for_robot", None)  # a law with per-robot identity (capture: its sweep parity)
        self.law = identify(config.tug_index(tug_id)) if identify is not None else law
        c = config.controller
        self.control_params = ControlParams(vmax_mps=c.vmax_mps, heading_hold_speed_mps=c.heading_hold_speed_mps,
                                            spacing_tolerance_m=c.spacing_tolerance_m)
        est = estimator or EstimatorParams()
        self.own = OwnEstimator(est)
        self.barge = BargeEstimator(est)
        self.neighbours = NeighbourTable(
            tug_id,
            NeighbourParams(timeout_s=config.timeouts.neighbour_s, comms_range_m=config.radio.comms_range_m, max_clock_skew_s=self.tuning.max_clock_skew_s),
            est,
        )
        self.counters = Counters()
        self.phase = Phase.CONNECTING
        self.reason = "no autopilot heartbeat yet"
        self.health = Health(0)
        self.control: ControlOutput | None = None
        self._started = self._aborted = False
        self._pending: list[Trigger] = []
        self._override: str | None = None
        self._hb: vh.VehicleHeartbeat | None = None
        self._requests: list[tuple[float, int]] = []  # (t, mode) sent, newest last
        self._arm_request: tuple[float, bool] | None = None
        self._refusal: str | None = None
        self._gps: vh.GpsRaw | None = None
        self._ekf_ok: bool | None = None
        self._attitude_seen = False
        self._fix_t: float | None = None
        self._barge_msg: tuple[int, float] | None = None
        self._attach: vh.AttachmentReport | None = None
        self._commands_seen: dict[str, tuple[float, int]] = {}  # issuer -> (t, seq) of the last acted on
        self._next: dict[str, float | None] = {"control": None, "state": None, "status": None}
        self._seq = {"state": 0, "status": 0}
        self._t = -math.inf
        self._logs: list[LogRecord] = []  # noted between ticks, emitted on the next one
        self._last_yaw: float | None = None  # ENU yaw of the last setpoint sent
        self._view: tuple[BargeEstimate, np.ndarray, np.ndarray, list | None] | None = None  # barge, neighbours, flags, heard
        self._relay = bool(getattr(self.law, "hears_announcements", False))  # the capture law's relay
        self._relay_kept: Any = None  # the relayed point the law steered by at the last tick (relay_keep)

    # ------------------------------------------------------------------ inbound
    def handle(self, event: Event) -> list[Command]:
        """Feed one event; returns the commands it causes (only a `Tick` causes any)."""
        if isinstance(event, Tick):
            return self._tick(event.t)
        if isinstance(event, Received):
            self._received(event)
        elif isinstance(event, vh.VehicleHeartbeat):
            self._heartbeat(event)
        elif isinstance(event, vh.GlobalPosition):
            self._position(event)
        elif isinstance(event, vh.Attitude):
            self.counters.add_verdict(self.own.update_heading(event.t, compass_to_yaw(event.yaw_ned_rad), -event.yaw_rate_radps), "heading")
            self._attitude_seen = True
        elif isinstance(event, vh.GpsRaw):
            self._gps = event
        elif isinstance(event, vh.EkfStatus):
            self._ekf_ok = event.position_ok
        elif isinstance(event, vh.AttachmentReport):
            self._attach = event
        elif isinstance(event, vh.StatusText):
            if event.severity <= 4:  # EMERGENCY..WARNING, e.g. "target not received last 3secs, stopping"
                self._logs.append(LogRecord(t=event.t, kind="autopilot", text=event.text))
        elif isinstance(event, vh.CommandAck):
            if not event.accepted and event.command in (vh.MavCmd.DO_SET_MODE, vh.MavCmd.COMPONENT_ARM_DISARM):
                self._refusal = f"autopilot refused {vh.MavCmd(event.command).name} ({vh.MavResult(event.result).name if event.result in vh.MavResult._value2member_map_ else event.result})"
        elif isinstance(event, Liveliness):
            if event.role == "tug":
                self.neighbours.liveliness(event.peer_id, event.alive)
        elif isinstance(event, InputDropped):
            self.counters.add("dropped", f"{event.channel}:{event.reason}")
        return []

    def _absurd(self, x: float, y: float, vx: float, vy: float) -> bool:
        return not all(map(math.isfinite, (x, y, vx, vy))) or math.hypot(x, y) > self.tuning.max_distance_m or math.hypot(vx, vy) > self.tuning.max_speed_mps

    def _position(self, ev: vh.GlobalPosition) -> None:
        if not (math.isfinite(ev.lat_deg) and math.isfinite(ev.lon_deg)):
            self.counters.add("rejected", "own:nan")
            return
        x, y = geodetic_to_enu(ev.lat_deg, ev.lon_deg, self.config.origin)
        if self._absurd(x, y, ev.vel_east_mps, ev.vel_north_mps):
            self.counters.add("rejected", "own:absurd")
            return
        if self._gps is not None and not self._gps.has_fix:
            return  # dead reckoning by the autopilot's EKF without GPS: not a fix
        h_acc = self._gps.h_acc_m if self._gps is not None else None
        verdict = self.own.update_fix(ev.t, np.array([x, y]), np.array([ev.vel_east_mps, ev.vel_north_mps]), h_acc)
        self.counters.add_verdict(verdict, "own")
        if verdict.used:
            self._fix_t = ev.t if self._fix_t is None else max(self._fix_t, ev.t)
            if not self._attitude_seen and ev.heading_rad is not None:
                self.own.update_heading(ev.t, compass_to_yaw(ev.heading_rad), None)

    def _heartbeat(self, hb: vh.VehicleHeartbeat) -> None:
        prev, self._hb = self._hb, hb
        if prev is None or self.phase not in CONTROLLING or self._override is not None:
            return
        # Ours: the mode we last requested, however late the heartbeat confirming it comes (after a quiet
        # link the core stops retrying, so the confirmation may come long after the request), and any
        # earlier request of the last mode_confirm_s (a heartbeat lagging behind our own quick changes).
        # Anything else, a mode we never asked for or a change away from our last request, is a human's.
        ours = {mode for t, mode in self._requests if hb.t - t <= self.tuning.mode_confirm_s}
        if self._requests:
            ours.add(self._requests[-1][1])
        if hb.mode != prev.mode and hb.mode not in ours:
            self._override = f"mode changed to {hb.mode_name} by someone else"
        elif prev.armed and not hb.armed and not (self._arm_request is not None and not self._arm_request[1]):
            self._override = "disarmed by someone else"

    def _received(self, ev: Received) -> None:
        msg, t = ev.message, ev.t
        if isinstance(msg, TugState):
            if ev.key_id and ev.key_id != msg.tug_id:
                self.counters.add("rejected", "neighbour:key_mismatch")
                return
            if self._absurd(msg.x_m, msg.y_m, msg.vx_mps, msg.vy_mps):
                self.counters.add("rejected", "neighbour:absurd")
                return
            # The comms-range model needs our position only (not the covariance): a cheaper prediction.
            own = self.own.position_at(t) if self.neighbours.params.comms_range_m is not None else None
            verdict = self.neighbours.receive(t, msg, own)
            if verdict is not Admission.ACCEPTED and verdict.counter is not None:  # (ACCEPTED counts nothing)
                self.counters.add(verdict.counter, f"neighbour:{verdict.value}")
        elif isinstance(msg, BargePose):
            self._barge_pose(t, msg)
        elif isinstance(msg, FleetCommand):
            self._fleet_command(msg)

    def _barge_pose(self, t: float, msg: BargePose) -> None:
        if self._absurd(msg.x_m, msg.y_m, msg.vx_mps, msg.vy_mps) or not all(
            map(math.isfinite, (msg.t, msg.yaw_rad, msg.yaw_rate_radps, msg.var_yaw_rad2, msg.cov_xx_m2, msg.cov_xy_m2, msg.cov_yy_m2))
        ):
            self.counters.add("rejected", "barge:absurd")
            return
        if msg.t > t + self.tuning.max_clock_skew_s:
            self.counters.add("rejected", "barge:future")
            return
        if t - msg.t > self.config.timeouts.barge_s:
            self.counters.add("stale", "barge:too_old")
            return
        if self._barge_msg is not None:
            if (msg.seq, msg.t) == self._barge_msg:
                self.counters.add("dropped", "barge:duplicate")
                return
            if msg.t <= self._barge_msg[1]:
                self.counters.add("stale", "barge:out_of_order")
                return
        cov = np.array([[msg.cov_xx_m2, msg.cov_xy_m2, 0.0], [msg.cov_xy_m2, msg.cov_yy_m2, 0.0], [0.0, 0.0, msg.var_yaw_rad2]])
        verdict = self.barge.update_pose(msg.t, np.array([msg.x_m, msg.y_m]), msg.yaw_rad, np.array([msg.vx_mps, msg.vy_mps]), msg.yaw_rate_radps, cov)
        self.counters.add_verdict(verdict, "barge")
        if verdict.used:
            self._barge_msg = (msg.seq, msg.t)

    def _fleet_command(self, msg: FleetCommand) -> None:
        if msg.target and msg.target != self.tug_id:
            return
        last = self._commands_seen.get(msg.issuer)
        if last is not None and (msg.t, msg.seq) <= last:
            return  # a repeat (or a late copy) of a command already acted on
        self._commands_seen[msg.issuer] = (msg.t, msg.seq)
        if msg.kind is FleetCommandKind.START:
            self._started, self._aborted = True, False
        elif msg.kind is FleetCommandKind.ABORT:
            self._started, self._aborted = False, True
            self._pending.append(Trigger.ABORT_CMD)
        elif msg.kind is FleetCommandKind.HOLD:
            self._pending.append(Trigger.HOLD_CMD)
        elif msg.kind is FleetCommandKind.RESUME:
            self._pending.append(Trigger.RESUME_CMD)

    # ------------------------------------------------------------------ tick
    def _tick(self, t: float) -> list[Command]:
        if t < self._t:
            self.counters.add("stale", "tick:backwards")
            return []
        self._t = t
        out: list[Command] = list(self._logs)
        self._logs.clear()
        own, barge = self.own.estimate(t), self.barge.estimate(t)
        if Trigger.RESUME_CMD in self._pending:
            for tug_id in self.neighbours.acknowledge_stale(t):
                out.append(LogRecord(t=t, kind="neighbour", text=f"{tug_id} silent: kept as a stationary obstacle (operator resume)"))
        self.control = None
        self._view = None
        if own is not None and barge is not None and own.heading_known:
            ids, positions = self.neighbours.field_positions(t, own.position_m, self.field.neighbour_range)
            attached = np.array([self.neighbours.holds_still(i) for i in ids], dtype=bool)
            # the relay: each neighbour's announcement comes with its last state (none once it is stale)
            heard = [self.neighbours.announcement(i, t) for i in ids] if self._relay else None
            self.control = compute(own, barge, positions, self.hull, self.field, self.law, self.control_params, attached,
                                   heard, self._relay_kept, t)
            self._view = (barge, positions, attached, heard)
        self._relay_kept = None if self.control is None else self.control.relay_kept
        link_ok = self._hb is not None and t - self._hb.t <= self.config.timeouts.link_s
        conditions = assess(self, t, own, link_ok)
        triggers = self._triggers(t, link_ok, conditions)
        phase_before = self.phase
        self.phase, taken = step(self.phase, triggers)
        self._pending.clear()
        for frm, trig, to in taken:
            kind = {Phase.FAULT: "fault", Phase.OVERRIDDEN: "override"}.get(to, "transition")
            out.append(LogRecord(t=t, kind=kind, text=f"{frm.name} -> {to.name} ({trig.value}: {self._why(trig, conditions)})"))
        self._set_reason(conditions)
        out += self._vehicle(t, phase_before, own, link_ok)
        out += self._publish(t, own, bool(taken))
        return out

    def _why(self, trigger: Trigger, conditions: list[Condition]) -> str:
        if trigger is Trigger.OVERRIDE:
            return self._override or "override"
        if trigger in (Trigger.FAULT, Trigger.LINK_LOST) and conditions:
            return conditions[0].reason
        return trigger.value

    def _triggers(self, t: float, link_ok: bool, conditions: list[Condition]) -> set[Trigger]:
        triggers = set(self._pending)
        if self._override is not None:
            triggers.add(Trigger.OVERRIDE)
        triggers.add(Trigger.LINK_UP if link_ok else Trigger.LINK_LOST)
        triggers.add(Trigger.FAULT if conditions else Trigger.HEALTHY)
        if self._started and link_ok and not conditions:
            triggers.add(Trigger.READY)
        ctl = self.control
        if ctl is not None and not any(c.health & (Health.NO_OWN_FIX | Health.BARGE_STALE) for c in conditions):
            # With an attachment sensor reporting, it alone decides: stopping (motors off) at the
            # capture tolerance while the magnet has not caught would leave the tug drifting, never
            # attached. Without one, the capture tolerance decides, with a release hysteresis.
            report = self._attach if self._attach is not None and t - self._attach.t <= self.tuning.attach_report_s else None
            tol = self.config.controller.capture_tolerance_m
            if report is not None:
                triggers.add(Trigger.CONTACT if report.attached else Trigger.RELEASED)
            elif ctl.clearance_m <= tol:
                triggers.add(Trigger.CONTACT)
            elif ctl.clearance_m > tol + self.tuning.release_margin_m:
                triggers.add(Trigger.RELEASED)
        return triggers

    def _set_reason(self, conditions: list[Condition]) -> None:
        self.health = Health(0)
        for c in conditions:
            self.health |= c.health
        if self._override is not None:
            self.health |= Health.OVERRIDDEN
        if self._hb is not None and self._hb.system_status == 5:
            self.health |= Health.VEHICLE_FAILSAFE
        p = self.phase
        if p is Phase.OVERRIDDEN:
            self.reason = f"overridden: {self._override}"
        elif p is Phase.CONNECTING:
            self.reason = "no autopilot heartbeat"
        elif p is Phase.WAITING:
            self.reason = waiting_reason(conditions, self._started, self._aborted)
        elif p is Phase.FAULT:
            self.reason = conditions[0].reason if conditions else "recovering"
        elif p is Phase.HOLD:
            self.reason = "operator hold"
        elif p is Phase.ATTACHED:
            sensor = self._attach is not None and self._attach.attached
            self.reason = "attached (sensor)" if sensor else "attached (capture tolerance)"
        else:
            hb = self._hb
            guided = hb is not None and hb.mode == _M.GUIDED and hb.armed
            self.reason = "approaching" if guided else (self._refusal or "switching to GUIDED and arming")

    def _request_mode(self, t: float, mode: int) -> list[Command]:
        hb = self._hb
        last = self._requests[-1] if self._requests else None
        # The heartbeat only proves the mode if it is newer than our last request for another mode.
        if hb is not None and hb.mode == mode and (last is None or last[1] == mode or hb.t > last[0]):
            return []
        if last is not None and last[1] == mode and t - last[0] < self.tuning.command_retry_s:
            return []
        self._requests = [r for r in self._requests if t - r[0] <= self.tuning.mode_confirm_s] + [(t, mode)]
        return [vh.SetMode(mode=mode)]

    def _request_arm(self, t: float, arm: bool) -> list[Command]:
        hb = self._hb
        last = self._arm_request
        if hb is not None and hb.armed == arm and (last is None or last[1] == arm or hb.t > last[0]):
            return []
        if last is not None and last[1] == arm and t - last[0] < self.tuning.command_retry_s:
            return []
        self._arm_request = (t, arm)
        return [vh.Arm(arm=arm)]

    def _vehicle(self, t: float, before: Phase, own, link_ok: bool) -> list[Command]:  # noqa: ANN001
        p = self.phase
        if p is Phase.OVERRIDDEN or p is Phase.CONNECTING or not link_ok:
            return []
        out: list[Command] = []
        if before is Phase.APPROACH and p is not Phase.APPROACH:
            # Stop first: if HOLD is refused or lost, a zero-speed target still stops the boat. Its
            # heading is the current one (or the last commanded one if the estimate went bad).
            yaw = own.yaw_rad if own is not None and math.isfinite(own.yaw_rad) else self._last_yaw
            if yaw is not None:
                out.append(vh.VelocitySetpoint(vel_east_mps=0.0, vel_north_mps=0.0, yaw_ned_rad=yaw_to_compass(yaw)))
        if p is Phase.APPROACH:
            out += self._request_mode(t, _M.GUIDED)
            out += self._request_arm(t, True)
            due, self._next["control"] = _due(t, self._next["control"], 1.0 / self.config.rates.control_hz)
            ctl = self.control
            if due and ctl is not None and ctl.valid:
                send_yaw = ctl.speed_mps == 0.0 or self.control_params.always_send_yaw
                self._last_yaw = ctl.yaw_rad
                out.append(vh.VelocitySetpoint(
                    vel_east_mps=float(ctl.velocity_mps[0]),
                    vel_north_mps=float(ctl.velocity_mps[1]),
                    yaw_ned_rad=yaw_to_compass(ctl.yaw_rad) if send_yaw else None,
                ))
        elif p in (Phase.ATTACHED, Phase.HOLD, Phase.FAULT):
            out += self._request_mode(t, _M.HOLD)
        elif p is Phase.WAITING and self._aborted:
            out += self._request_mode(t, _M.HOLD)
            out += self._request_arm(t, False)
        return out

    def _announcement(self) -> tuple[float | None, float | None, float | None, float | None]:
        """The relay's announcement for the own state (docs/capture.md §2 L): while attached, the free landing
        points beside the tug that it verifies from its own view (this tick's neighbours), as arc coordinates,
        and on a side with none the gap hint passed on from what those neighbours announced."""
        ctl, view = self.control, self._view
        if not (self._relay and self.phase is Phase.ATTACHED and ctl is not None and ctl.valid and view is not None):
            return None, None, None, None
        barge, positions, attached, heard = view
        r_n = body_frame(positions, barge) if len(positions) else np.zeros((0, 2))
        return self.law.announcement_of_one(ctl.body_position_m, r_n, attached, self.hull, self.field, heard)

    def _publish(self, t: float, own, changed: bool) -> list[Command]:  # noqa: ANN001
        out: list[Command] = []
        rates = self.config.rates
        due, self._next["state"] = _due(t, self._next["state"], 1.0 / rates.state_hz)
        if due and own is not None and own.heading_known:
            (x, y), (vx, vy) = own.position_m.tolist(), own.velocity_mps.tolist()  # Python floats, as the wire wants
            (cxx, cxy), (_, cyy) = own.position_cov_m2.tolist()
            if all(map(math.isfinite, (x, y, vx, vy, cxx, cxy, cyy, own.yaw_rad))):
                relay_ccw, relay_cw, hint_ccw, hint_cw = self._announcement()
                self._seq["state"] = (self._seq["state"] + 1) % 2**32
                out.append(Publish(kind=PublishKind.STATE, message=TugState(
                    tug_id=self.tug_id, seq=self._seq["state"], t=t, x_m=x, y_m=y, vx_mps=vx, vy_mps=vy,
                    cov_xx_m2=cxx, cov_xy_m2=cxy, cov_yy_m2=cyy,
                    yaw_rad=float(own.yaw_rad), phase=WirePhase[self.phase.name], attached=self.phase is Phase.ATTACHED,
                    relay_ccw_m=relay_ccw, relay_cw_m=relay_cw, hint_ccw_m=hint_ccw, hint_cw_m=hint_cw,
                )))
        due, self._next["status"] = _due(t, self._next["status"], 1.0 / rates.status_hz)
        if due or changed:
            self._seq["status"] = (self._seq["status"] + 1) % 2**32
            reason = self.reason.encode("utf-8")[:64].decode("utf-8", "ignore")
            out.append(Publish(kind=PublishKind.STATUS, message=TugStatus(
                tug_id=self.tug_id, seq=self._seq["status"], t=t, phase=WirePhase[self.phase.name],
                health=self.health, reason=reason, dropped=self.counters.total("dropped") % 2**32,
                rejected=self.counters.total("rejected") % 2**32, stale=self.counters.total("stale") % 2**32,
                version=__version__,
            )))
        return out
