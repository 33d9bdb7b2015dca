"""The SITL composition: one world, one emulated Rover per tug, one barge tracker, stepped by sim time.

Per physics step (``world.dt``, 100 Hz by default): the sensor readings that became available go into
each body's :class:`~sitl.ahrs.Ahrs`; on autopilot loop steps (SCHED_LOOP_RATE, Rover's default 50 Hz)
each autopilot gets its navigation solution and runs one loop, and its (left, right) mixer output
becomes the world's held motor command; the world advances one step; attachment changes go to the
vehicles (TS_ATTACH). MAVLink traffic is the caller's: :meth:`Sim.receive` and :meth:`Sim.poll` per
vehicle index (tugs 0..N-1 in config order, the barge tracker N), exactly the server's port order.

World ENU to ArduPilot's NED happens in :class:`~sitl.ahrs.Ahrs` (through :mod:`tugswarm.core.frames`).

Pure-ish: no clock, socket or global randomness (the world's noise comes from the seed); it holds
mutable simulation state.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from sitl.ahrs import Ahrs
from sitl.autopilot import Autopilot
from sitl.barge import BargeParams
from sitl.contact import ContactParams
from sitl.environment import EnvironmentParams
from sitl.params import AutopilotParams, ParamTable
from sitl.sensors import BARGE
from sitl.telemetry import Geo
from sitl.vehicle import Vehicle
from sitl.world import World
from tugswarm.config import ConfigError, FleetConfig
from tugswarm.core.frames import GeoOrigin

__all__ = ["Sim", "SimOptions"]


@dataclass(frozen=True, slots=True)
class SimOptions:
    """SITL settings that are not part of the fleet config (yet)."""

    loop_hz: float = 50.0
    """Autopilot loop rate (Rover's SCHED_LOOP_RATE default); telemetry is polled at this rate too."""
    boot_s: float = 1.0
    """How long each autopilot stays in INITIALISING."""
    client_timeout_s: float = 10.0
    unix_epoch_s: float = 0.0
    """Wall-clock time at sim time 0 for SYSTEM_TIME (the impure caller reads the clock)."""
    param_overrides: tuple[tuple[str, float], ...] = ()
    """ArduPilot parameters (NAME, value) applied to every tug autopilot (a ``.parm`` list)."""
    environment: EnvironmentParams | None = None


class Sim:
    """World + autopilots + vehicles. Build with :meth:`from_config` or directly.

    Args:
        world: the physics world (its tug order is the vehicle order).
        origin: the fleet origin.
        sysids: MAVLink system ids of the tugs, then the barge tracker's.
        options: see :class:`SimOptions`.

    Raises:
        ValueError: the sysids do not match the world (one per tug plus the tracker), or a parameter
            override names an unknown parameter.
    """

    def __init__(self, world: World, origin: GeoOrigin, sysids: Sequence[int], options: SimOptions | None = None) -> None:
        opts = options or SimOptions()
        if len(sysids) != world.n_tugs + 1:
            raise ValueError(f"sysids: need {world.n_tugs + 1} (tugs + barge tracker), got {len(sysids)}")
        self.world = world
        self.options = opts
        self.n = world.n_tugs
        geo = Geo(origin)
        self.ahrs = [Ahrs() for _ in range(self.n + 1)]
        self.autopilots: list[Autopilot] = []
        self.vehicles: list[Vehicle] = []
        for i, sysid in enumerate(sysids):
            tracker = i == self.n
            table = ParamTable(AutopilotParams(sysid=int(sysid)), () if tracker else opts.param_overrides)
            ap = Autopilot(table, boot_s=opts.boot_s, tracker=tracker)
            self.autopilots.append(ap)
            self.vehicles.append(Vehicle(ap, self.ahrs[i], geo, client_timeout_s=opts.client_timeout_s,
                                         unix_epoch_s=opts.unix_epoch_s))
        self._loop_every = max(1, round(1.0 / (opts.loop_hz * world.dt)))
        self._cmd = np.zeros((self.n, 2))
        self._attached = np.zeros(self.n, dtype=bool)
        self._attachment_changes = -1  # compare at the first step (tugs may start attached)
        self._feed_sensors()

    @classmethod
    def from_config(cls, cfg: FleetConfig, seed: int | None = None, options: SimOptions | None = None) -> Sim:
        """Build from a fleet config (start poses, hull, sysids, physics rate, ``sitl.autopilot_params``).

        ``options.param_overrides`` are applied after the config's ``sitl.autopilot_params``.

        Raises:
            ConfigError: ``sitl.autopilot_params`` names a parameter the emulated Rover does not have.
        """
        opts = options or SimOptions(client_timeout_s=cfg.sitl.client_timeout_s)
        for i, (name, value) in enumerate(cfg.sitl.autopilot_params):
            try:
                ParamTable(overrides=((name, value),))
            except ValueError as err:
                raise ConfigError(cfg.source, f"sitl.autopilot_params[{i}]", str(err)) from None
        opts = replace(opts, param_overrides=tuple(cfg.sitl.autopilot_params) + opts.param_overrides)
        poses = [(t.start_xy_m[0], t.start_xy_m[1], math.radians(t.start_yaw_deg)) for t in cfg.tugs]
        barge = (cfg.barge.start_xy_m[0], cfg.barge.start_xy_m[1], math.radians(cfg.barge.start_yaw_deg))
        world = World.create(tug_start_poses=poses, barge_start_pose=barge,
                             barge_params=BargeParams.flat_box(cfg.hull), env_params=opts.environment,
                             # the workspace incidents use the fleet's workspace, not the 8 m default
                             contact_params=ContactParams(workspace_radius_m=cfg.field.workspace_radius),
                             seed=cfg.fleet.seed if seed is None else seed, physics_hz=cfg.sitl.physics_hz)
        return cls(world, cfg.origin, [t.sysid for t in cfg.tugs] + [cfg.barge.sysid], opts)

    @property
    def t(self) -> float:
        return self.world.t

    def _feed_sensors(self) -> None:
        for reading in self.world.sensor_readings() + self.world.barge_sensor_readings():
            ahrs = self.ahrs[self.n if reading.source == BARGE else reading.source]
            if hasattr(reading, "x_m"):
                ahrs.update_gps(reading.t_s, reading.x_m, reading.y_m, reading.vx_mps, reading.vy_mps,
                                reading.h_acc_m)
            else:
                ahrs.update_compass(reading.t_s, reading.yaw_rad, reading.yaw_rate_rps)

    def step(self) -> None:
        """One physics step (autopilots run on every ``loop_every``-th step, as at SCHED_LOOP_RATE)."""
        world = self.world
        t = world.t
        if world.step_count % self._loop_every == 0:
            dt_loop = self._loop_every * world.dt
            outs = []
            for ahrs, ap in zip(self.ahrs, self.autopilots, strict=True):
                nav = ahrs.nav(t)
                if nav is not None:
                    ap.nav = nav  # ap.update_nav(nav), without the call (21 of them per loop at 20 tugs)
                outs.append(ap.step(t, dt_loop))
            if self.n:
                self._cmd[:] = outs[:self.n]  # one numpy call, not two element writes per tug
        world.step(self._cmd)
        self._feed_sensors()
        if world.attachment_changes != self._attachment_changes:  # a capture or release this step
            self._attachment_changes = world.attachment_changes
            attached = world.attached
            for i in np.flatnonzero(attached != self._attached):
                self.vehicles[i].set_attached(bool(attached[i]))
            self._attached = attached

    @property
    def is_loop_step(self) -> bool:
        """True when the next :meth:`step` runs the autopilots (poll telemetry right after it)."""
        return self.world.step_count % self._loop_every == 0

    @property
    def next_loop_t(self) -> float:
        """Sim time of the next autopilot loop: where a command received now first acts."""
        n = self.world.step_count
        return (n + (-n) % self._loop_every) * self.world.dt

    def receive(self, index: int, data: bytes, client: Hashable) -> None:
        self.vehicles[index].receive(data, client, self.world.t)

    def poll(self, index: int) -> list[tuple[Hashable, bytes]]:
        return self.vehicles[index].poll(self.world.t)
