"""Test helpers for the tug core: a config, a scripted vehicle, and a loop that drives a `TugCore`.

`ScriptedVehicle` is a *script*, not an emulation of ArduPilot (that is `sitl/`, used by the pair test
in tests/integration/). It produces the vehicle events a tug core consumes (heartbeat, position,
attitude, GPS, attachment) from a plain kinematic boat, and reacts to the core's commands the way the
reference says Rover does at the level the core cares about: DO_SET_MODE changes the mode and is
acked, ARM arms, a velocity target is followed only in GUIDED and armed, for at most 3 s. Faults are
scripted by flipping its fields (``link_up``, ``gps_fix``, ``position_offset_m``...).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tugswarm.config import FleetConfig, parse_config
from tugswarm.core import vehicle as vh
from tugswarm.core.commands import Publish, PublishKind
from tugswarm.core.events import Received, Tick
from tugswarm.core.frames import enu_to_geodetic, wrap_pi, yaw_to_compass
from tugswarm.core.messages import BargePose, FleetCommand, FleetCommandKind, TugState
from tugswarm.core.node import TugCore

__all__ = ["make_config", "ScriptedVehicle", "barge_pose", "fleet_command", "Loop", "setpoints", "published"]


def make_config(**overrides: Any) -> FleetConfig:
    """The demo fleet (three 0.5 m tugs around a 2 m x 0.7 m barge), with table overrides."""
    raw: dict[str, Any] = {
        "fleet": {"name": "test", "seed": 1},
        "origin": {"lat_deg": 38.9829, "lon_deg": -76.4841, "alt_m": 0.0},
        "barge": {"vertices_m": [[1.0, -0.35], [1.0, 0.35], [-1.0, 0.35], [-1.0, -0.35]]},
        "field": {"ds": 1.5, "dmin": 0.2, "nu": 5000.0, "kappa": 2.0, "k": 0.15, "workspace_radius": 8.0, "robot_radius": 0.25},
        "controller": {"law": "paper", "vmax_mps": 0.3, "capture_tolerance_m": 0.05},
        "tugs": [
            {"id": "tug1", "sysid": 1, "start_xy_m": [0.0, 3.0]},
            {"id": "tug2", "sysid": 2, "start_xy_m": [-3.0, -1.5]},
            {"id": "tug3", "sysid": 3, "start_xy_m": [3.0, -1.5]},
        ],
    }
    for key, value in overrides.items():  # "section__key" sets one key; a bare name replaces a section
        section, _, name = key.partition("__")
        if name:
            raw.setdefault(section, {})[name] = value
        else:
            raw[section] = value
    return parse_config(raw, "<test>")


@dataclass
class ScriptedVehicle:
    """A kinematic boat behind a Rover-like command surface (see the module doc)."""

    config: FleetConfig
    x: float
    y: float
    yaw: float = 0.0
    sysid: int = 1
    mode: int = vh.RoverMode.HOLD
    armed: bool = False
    link_up: bool = True
    gps_fix: bool = True
    position_offset_m: tuple[float, float] = (0.0, 0.0)
    turn_rate_max_radps: float = 1.0
    accept_modes: bool = True
    attached: bool | None = None
    """None: no attachment sensor; True/False: what TS_ATTACH reports."""
    target: tuple[float, float, float | None, float] | None = None
    """(vel_east, vel_north, yaw_ned or None, t received)."""
    moored: bool = False
    """Stays where it is whatever it is told (a test of the core's memory, which the tug's motion would blur)."""
    vx: float = 0.0
    vy: float = 0.0
    received: list[Any] = field(default_factory=list)
    """Every vehicle command that reached the vehicle (none while the link is down)."""

    def heartbeat(self, t: float) -> vh.VehicleHeartbeat:
        base = 1 | (128 if self.armed else 0) | (8 if self.mode == vh.RoverMode.GUIDED else 0)
        return vh.VehicleHeartbeat(
            t=t, sysid=self.sysid, vehicle_type=11, autopilot=3, base_mode=base, mode=int(self.mode),
            mode_name=vh.mode_name(int(self.mode)), armed=self.armed, system_status=3 if self.mode == vh.RoverMode.HOLD else 4,
        )

    def position(self, t: float) -> vh.GlobalPosition:
        lat, lon = enu_to_geodetic(self.x + self.position_offset_m[0], self.y + self.position_offset_m[1], self.config.origin)
        return vh.GlobalPosition(
            t=t, time_boot_s=t, lat_deg=lat, lon_deg=lon, alt_m=0.0, relative_alt_m=0.0,
            vel_north_mps=self.vy, vel_east_mps=self.vx, vel_down_mps=0.0, heading_rad=yaw_to_compass(self.yaw),
        )

    def attitude(self, t: float) -> vh.Attitude:
        return vh.Attitude(t=t, time_boot_s=t, roll_rad=0.0, pitch_rad=0.0, yaw_ned_rad=wrap_pi(math.pi / 2 - self.yaw), yaw_rate_radps=0.0)

    def gps(self, t: float) -> vh.GpsRaw:
        lat, lon = enu_to_geodetic(self.x, self.y, self.config.origin)
        return vh.GpsRaw(
            t=t, time_s=t, fix_type=3 if self.gps_fix else 1, lat_deg=lat if self.gps_fix else None,
            lon_deg=lon if self.gps_fix else None, alt_m=0.0, hdop=0.8, h_acc_m=0.05, vel_acc_mps=0.1,
            ground_speed_mps=math.hypot(self.vx, self.vy), cog_rad=None, satellites=12,
        )

    def events(self, t: float, every: int, k: int) -> list[Any]:
        """The vehicle's outputs at step ``k`` (heartbeat every ``every`` steps, the rest each step)."""
        if not self.link_up:
            return []
        out: list[Any] = []
        if k % every == 0:
            out.append(self.heartbeat(t))
        out.append(self.gps(t))
        if self.gps_fix:
            out.append(self.position(t))
        out.append(self.attitude(t))
        if self.attached is not None and k % 5 == 0:
            out.append(vh.AttachmentReport(t=t, time_boot_s=t, attached=self.attached))
        return out

    def command(self, t: float, cmd: Any) -> list[Any]:
        """Apply one core command; returns the autopilot's answer (a COMMAND_ACK or nothing)."""
        if not self.link_up or not isinstance(cmd, (vh.SetMode, vh.Arm, vh.VelocitySetpoint)):
            return []
        self.received.append(cmd)
        if isinstance(cmd, vh.SetMode):
            if self.accept_modes:
                self.mode = cmd.mode
            return [vh.CommandAck(t=t, command=vh.MavCmd.DO_SET_MODE, result=0 if self.accept_modes else 4)]
        if isinstance(cmd, vh.Arm):
            self.armed = cmd.arm
            return [vh.CommandAck(t=t, command=vh.MavCmd.COMPONENT_ARM_DISARM, result=0)]
        if isinstance(cmd, vh.VelocitySetpoint):
            self.target = (cmd.vel_east_mps, cmd.vel_north_mps, cmd.yaw_ned_rad, t)
        return []

    def step(self, t: float, dt: float) -> None:
        """Move: follow the velocity target's heading at its speed (GUIDED, armed, < 3 s old), else stop."""
        fresh = self.target is not None and t - self.target[3] <= 3.0
        if self.mode != vh.RoverMode.GUIDED or not self.armed or not fresh or self.moored:
            self.vx = self.vy = 0.0
            return
        assert self.target is not None
        ve, vn, yaw_ned, _ = self.target
        speed = math.hypot(ve, vn)
        heading = math.atan2(vn, ve) if speed > 0 else (math.pi / 2 - yaw_ned if yaw_ned is not None else math.pi / 2)
        err = wrap_pi(heading - self.yaw)
        self.yaw = wrap_pi(self.yaw + max(-self.turn_rate_max_radps * dt, min(self.turn_rate_max_radps * dt, err)))
        self.vx, self.vy = speed * math.cos(self.yaw), speed * math.sin(self.yaw)
        self.x += self.vx * dt
        self.y += self.vy * dt


def barge_pose(t: float, seq: int, x: float = 0.0, y: float = 0.0, yaw: float = 0.0, vx: float = 0.0, vy: float = 0.0) -> Received:
    msg = BargePose(seq=seq, t=t, x_m=x, y_m=y, yaw_rad=yaw, vx_mps=vx, vy_mps=vy, yaw_rate_radps=0.0,
                    cov_xx_m2=1e-4, cov_xy_m2=0.0, cov_yy_m2=1e-4, var_yaw_rad2=1e-4)
    return Received(t=t, message=msg)


def neighbour_state(t: float, seq: int, tug_id: str, x: float, y: float, vx: float = 0.0, vy: float = 0.0) -> TugState:
    return TugState(tug_id=tug_id, seq=seq, t=t, x_m=x, y_m=y, vx_mps=vx, vy_mps=vy, cov_xx_m2=1e-4,
                    cov_xy_m2=0.0, cov_yy_m2=1e-4, yaw_rad=0.0, phase=2, attached=False)


def fleet_command(t: float, seq: int, kind: FleetCommandKind, target: str = "") -> Received:
    return Received(t=t, message=FleetCommand(kind=kind, seq=seq, t=t, issuer="launcher", target=target))


def setpoints(commands: list[Any]) -> list[vh.VelocitySetpoint]:
    return [c for c in commands if isinstance(c, vh.VelocitySetpoint)]


def published(commands: list[Any], kind: PublishKind) -> list[Any]:
    return [c.message for c in commands if isinstance(c, Publish) and c.kind is kind]


class Loop:
    """Drives one core against one scripted vehicle and a scripted barge at ``dt`` (10 Hz by default).

    Each step: the vehicle's events, the barge pose (unless ``barge_up`` is False), any extra events
    (``extra(t, k)``), then a Tick; the tick's commands go to the vehicle (acks come back next step).
    Every command the core returned is kept in ``log`` as ``(t, command)``.
    """

    def __init__(self, core: TugCore, vehicle: ScriptedVehicle, dt: float = 0.1, extra=None) -> None:  # noqa: ANN001
        self.core, self.vehicle, self.dt, self.extra = core, vehicle, dt, extra
        self.t, self.k, self.barge_seq = 0.0, 0, 0
        self.barge_up = True
        self.barge_xy = (0.0, 0.0)
        self.log: list[tuple[float, Any]] = []
        self.inbox: list[Any] = []

    def feed(self, event: Any) -> list[Any]:
        out = self.core.handle(event)
        self.log.extend((self.t, c) for c in out)
        return out

    def step(self) -> list[Any]:
        t, k = self.t, self.k
        for ev in self.inbox + self.vehicle.events(t, every=10, k=k):
            self.feed(ev)
        self.inbox = []
        if self.barge_up:
            self.barge_seq += 1
            self.feed(barge_pose(t, self.barge_seq, *self.barge_xy))
        if self.extra is not None:
            for ev in self.extra(t, k):
                self.feed(ev)
        out = self.feed(Tick(t=t))
        for cmd in out:
            self.inbox += self.vehicle.command(t, cmd)
        self.vehicle.step(t, self.dt)
        self.k += 1
        self.t = round((self.k) * self.dt, 9)
        return out

    def run(self, seconds: float) -> list[Any]:
        out: list[Any] = []
        for _ in range(int(round(seconds / self.dt))):
            out += self.step()
        return out

    def start(self, seq: int = 1) -> None:
        self.feed(fleet_command(self.t, seq, FleetCommandKind.START))

    def command(self, kind: FleetCommandKind, seq: int) -> None:
        self.feed(fleet_command(self.t, seq, kind))


def own_position(core: TugCore, t: float) -> np.ndarray:
    est = core.own.estimate(t)
    assert est is not None
    return est.position_m


# --------------------------------------------------------------------------------------------------
# The in-memory pair: real TugCores + real MavlinkSessions <-> MAVLink bytes <-> the real SITL
# (sitl.sim.Sim: world, emulated Rover autopilots, vehicles). No sockets, no clock: sim time only.
# --------------------------------------------------------------------------------------------------


class SitlPair:
    """Closes the loop between tug cores and the SITL in memory (h11's ConnectionPair for a control loop).

    Per physics step of the SITL: each vehicle's outgoing MAVLink bytes go through the tug's
    `MavlinkSession` into its core; at the control rate each core gets the barge pose (the world's
    truth: the barge bridge is not part of this pair), the other tugs' published states (an in-memory
    zenoh with an optional latency and loss model, seeded) and a Tick; what the core returns is encoded
    by the session and delivered to the vehicle as a client named ``"daemon"``. A second client,
    ``"gcs"``, lets a test act as a human at a ground station.

    Args:
        config: the fleet config; every tug in it has a core unless ``tug_ids`` says otherwise.
        link_up: per tug id, False to cut its MAVLink link (both directions) from the next step on.
        barge_up: False stops the barge poses.
    """

    def __init__(self, config: FleetConfig, tug_ids: list[str] | None = None, *, latency_s: float = 0.0,
                 loss: float = 0.0, seed: int = 0) -> None:
        from sitl.sim import Sim
        from tugswarm.codec.mavlink import MavlinkSession

        self.config = config
        self.sim = Sim.from_config(config)
        self.ids = [t.id for t in config.tugs]
        self.cored = self.ids if tug_ids is None else tug_ids
        self.cores = {i: TugCore(config, i) for i in self.cored}
        self.sessions = {i: MavlinkSession(vehicle_sysid=config.tug(i).sysid, link_timeout_s=config.timeouts.link_s)
                         for i in self.cored}
        self.link_up = dict.fromkeys(self.ids, True)
        self.barge_up = True
        self.latency_s, self.loss = latency_s, loss
        self.rng = np.random.default_rng(seed)
        self.dt = self.sim.world.dt
        self.tick_every = max(1, round(1.0 / (config.rates.control_hz * self.dt)))
        self.k = 0
        self.barge_seq = 0
        self.log: list[tuple[float, str, Any]] = []
        """Every command a core returned: (t, tug id, command)."""
        self._bus: list[tuple[float, str, Any]] = []  # (deliver at, publisher, TugState)
        self._pending: dict[str, list[Any]] = {i: [] for i in self.cored}

    @property
    def t(self) -> float:
        return round(self.sim.t, 9)

    def index(self, tug_id: str) -> int:
        return self.ids.index(tug_id)

    def autopilot(self, tug_id: str) -> Any:
        return self.sim.autopilots[self.index(tug_id)]

    def broadcast(self, message: Any) -> None:
        """Put a fleet message (a `FleetCommand`) on every core's inbox for the next control tick."""
        for i in self.cored:
            self._pending[i].append(Received(t=self.t, message=message))

    def start(self, seq: int = 1) -> None:
        self.broadcast(FleetCommand(kind=FleetCommandKind.START, seq=seq, t=self.t, issuer="launcher"))

    def gcs_set_mode(self, tug_id: str, mode: int) -> None:
        """A human at a ground station (sysid 255) changes the mode with DO_SET_MODE."""
        from pymavlink.dialects.v20 import ardupilotmega as ml

        mav = ml.MAVLink(None, srcSystem=255, srcComponent=190)
        msg = mav.command_long_encode(self.config.tug(tug_id).sysid, 1, 176, 0, 1, mode, 0, 0, 0, 0, 0)
        self.sim.receive(self.index(tug_id), bytes(msg.pack(mav)), "gcs")

    def step(self) -> None:
        sim = self.sim
        sim.step()
        t = self.t
        events: dict[str, list[Any]] = {i: [] for i in self.cored}
        for n, i in enumerate(self.ids):
            for client, data in sim.poll(n):
                if i in events and client == "daemon" and self.link_up[i]:
                    events[i] += self.sessions[i].receive(data, t)
        control = self.k % self.tick_every == 0
        if control:
            pose = None
            if self.barge_up:
                b = sim.world.barge_state()
                self.barge_seq += 1
                pose = BargePose(seq=self.barge_seq, t=t, x_m=float(b.position_m[0]), y_m=float(b.position_m[1]),
                                 yaw_rad=float(b.yaw_rad), vx_mps=float(b.velocity_world_mps[0]),
                                 vy_mps=float(b.velocity_world_mps[1]), yaw_rate_radps=0.0, cov_xx_m2=1e-4,
                                 cov_xy_m2=0.0, cov_yy_m2=1e-4, var_yaw_rad2=1e-4)
            due = [(a, p, m) for a, p, m in self._bus if a <= t + 1e-9]
            self._bus = [(a, p, m) for a, p, m in self._bus if a > t + 1e-9]
            for i in self.cored:
                if pose is not None:
                    events[i].append(Received(t=t, message=pose))
                events[i] += [Received(t=t, message=m, key_id=p) for _, p, m in due if p != i]
                events[i] += self._pending[i]
                self._pending[i] = []
                events[i].append(Tick(t=t))
        for i in self.cored:
            n = self.index(i)
            frames = self.sessions[i].on_tick(t) if control else []
            for event in events[i]:
                for cmd in self.cores[i].handle(event):
                    self.log.append((t, i, cmd))
                    if isinstance(cmd, Publish):
                        if cmd.kind is PublishKind.STATE and self.rng.random() >= self.loss:
                            self._bus.append((t + self.latency_s, i, cmd.message))
                    elif isinstance(cmd, (vh.SetMode, vh.Arm, vh.VelocitySetpoint)):
                        frames.append(self.sessions[i].encode(cmd))
            if self.link_up[i]:
                for frame in frames:
                    sim.receive(n, frame, "daemon")
        self.k += 1

    def run(self, seconds: float) -> None:
        for _ in range(int(round(seconds / self.dt))):
            self.step()

    def commands(self, tug_id: str, since: float = -1.0) -> list[Any]:
        """Vehicle commands the core of ``tug_id`` returned at or after ``since``."""
        return [c for t, i, c in self.log if i == tug_id and t >= since and isinstance(c, (vh.SetMode, vh.Arm, vh.VelocitySetpoint))]

    def clearance(self, tug_id: str) -> float:
        """The tug's true hull clearance (SITL truth, barge frame, minus the field's robot radius)."""
        ts, b = self.sim.world.tug_state(), self.sim.world.barge_state()
        p = ts.position_m[self.index(tug_id)] - b.position_m
        c, s = math.cos(-b.yaw_rad), math.sin(-b.yaw_rad)
        r = np.array([c * p[0] - s * p[1], s * p[0] + c * p[1]])
        return float(self.config.hull.signed_distance(r)) - self.config.field.robot_radius
