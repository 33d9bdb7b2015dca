"""The SITL world: N tugs, one barge, current and wind, contact and capture, sensors, ground truth.

PURE and seeded: no clock, no sockets, no logging, no global randomness. Time advances only through
:meth:`World.step` (one fixed physics step, ``1 / physics_hz`` s); every random draw comes from
generators spawned from the spec's seed, so the same spec and the same command sequence reproduce the
same trajectory and the same measurements bit for bit.

Frames and units: world ENU at the fleet origin (x east, y north, metres), yaw counter-clockwise from
+x (radians, reported wrapped to (-pi, pi]); body frames x forward, y to port; body velocities
``[u, v, r]`` (m/s, m/s, rad/s). The barge's body frame is the controller's hull frame.

Stable API (consumed by the autopilot emulation and the SITL server)::

    world = World.create(tug_params=TugModelParams(), barge_params=BargeParams(),
                         env_params=EnvironmentParams(), gps_params=GpsParams(),
                         compass_params=CompassParams(), contact_params=ContactParams(),
                         tug_start_poses=[[x, y, yaw], ...], barge_start_pose=(x, y, yaw),
                         seed=0, physics_hz=100.0, integrator="rk4")   # or World(WorldSpec(...))
    world.step(motor_commands)        # (N, 2) left/right in [-1, 1], or None to hold the last ones
    world.set_motor_commands(ids, c)  # update only some tugs (ids (k,), c (k, 2)); held until changed
    world.t, world.dt, world.step_count, world.n_tugs
    world.tug_state()                 # TugState: position_m (N,2), yaw_rad (N,), body_velocity (N,3),
                                      #   velocity_world_mps (N,2), attached (N,), thrust_n (N,2)
    world.barge_state()               # BargeState: position_m (2,), yaw_rad, body_velocity (3,), velocity_world_mps (2,)
    world.attached                    # (N,) bool
    world.attachment_changes          # int, +1 at every capture or release
    world.attach_points               # (N, 2) bow contact point in the barge frame, NaN when free
    world.attach_poses                # (N, 3) [x, y, yaw] of the tug in the barge frame, NaN when free
    world.sensor_readings()           # tug GpsReading / CompassReading that became available since the last call
    world.barge_sensor_readings()     # the barge tracker's own readings (source = sensors.BARGE)
    world.incidents                   # list[Incident], in time order
    world.truth_record()              # TruthRecord snapshot (log it every k steps for a fixed rate)
    world.release(i)                  # detach tug i (its magnet stays off until it is clear of the hull)

Commands map straight to the thrusters (see :mod:`sitl.dynamics`); an emulated autopilot's mixer output
(left, right) in [-1, 1] is exactly this input. A command is saturated, never rejected.

One step: thruster lag -> propeller and wind wrenches -> integrate (RK4 by default) the free tugs and the
barge composite (barge + attached tugs, :mod:`sitl.barge`) -> attached tugs follow the barge -> ``t += dt``
-> contacts (tug-tug, then tug-barge: capture, impacts, position correction, impulses; :mod:`sitl.contact`)
-> workspace check -> sensors sample at the new ``t`` -> the environment's variation advances.
A start pose whose bow is within the capture tolerance of the hull is captured at construction (handy
for scenarios that begin attached); overlapping start poses are separated at construction.

Readings are drained: :meth:`World.sensor_readings` returns what became available since the previous call
(called once per step, that is "this step"), each stamped with its measurement time ``t_s`` and
``available_t_s = t_s + latency``. Incidents accumulate in :attr:`World.incidents` (never cleared).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sitl import contact as ct
from sitl.barge import BargeParams, BargeState, Composite
from sitl.contact import ContactParams, Incident
from sitl.dynamics import TugModelParams, TugState, mass_matrices, rk4_tugs, semi_implicit_tugs, tug_outline
from sitl.environment import Environment, EnvironmentParams, vessel_wind
from sitl.sensors import BARGE, CompassBank, CompassParams, GpsBank, GpsParams
from sitl.tug_rk4 import TugRk4

__all__ = ["WorldSpec", "World", "TugState", "BargeState", "TruthRecord"]

_INTEGRATORS = {"rk4": rk4_tugs, "semi_implicit": semi_implicit_tugs}  # rk4 runs as sitl.tug_rk4.TugRk4


def _tug_reading_order(r: Any) -> tuple[float, float, int]:
    return r.available_t_s, r.t_s, r.source


def _barge_reading_order(r: Any) -> tuple[float, float]:
    return r.available_t_s, r.t_s


def _wrap(a: np.ndarray | float) -> np.ndarray | float:
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


@dataclass(frozen=True, slots=True)
class WorldSpec:
    """Everything that defines a run. Raises ValueError naming the field when invalid."""

    tug_start_poses: tuple[tuple[float, float, float], ...]
    """(N, 3) ``[x, y, yaw]`` start poses, world frame."""
    barge_start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tug: TugModelParams = field(default_factory=TugModelParams)
    barge: BargeParams = field(default_factory=BargeParams)
    environment: EnvironmentParams = field(default_factory=EnvironmentParams)
    gps: GpsParams = field(default_factory=GpsParams)
    compass: CompassParams = field(default_factory=CompassParams)
    contact: ContactParams = field(default_factory=ContactParams)
    barge_gps: GpsParams | None = None
    """The barge tracker's GPS; None = same model as the tugs'."""
    barge_compass: CompassParams | None = None
    seed: int = 0
    physics_hz: float = 100.0
    integrator: str = "rk4"
    """``"rk4"`` (classical RK4) or ``"semi_implicit"`` (symplectic Euler, about half the step cost at
    small N); used for the tugs and the barge composite alike."""

    def __post_init__(self) -> None:
        poses = np.asarray(self.tug_start_poses, dtype=float).reshape(-1, 3) if len(self.tug_start_poses) else np.zeros((0, 3))
        if not np.all(np.isfinite(poses)):
            raise ValueError("tug_start_poses: must be finite")
        object.__setattr__(self, "tug_start_poses", tuple(tuple(map(float, p)) for p in poses))
        barge = tuple(map(float, self.barge_start_pose))
        if len(barge) != 3 or not all(math.isfinite(x) for x in barge):
            raise ValueError(f"barge_start_pose: must be 3 finite numbers [x, y, yaw], got {self.barge_start_pose}")
        object.__setattr__(self, "barge_start_pose", barge)
        if int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"seed: must be a non-negative integer, got {self.seed}")
        if not 10.0 <= self.physics_hz <= 1000.0:
            raise ValueError(f"physics_hz: must be in 10..1000, got {self.physics_hz}")
        if self.integrator not in _INTEGRATORS:
            raise ValueError(f"integrator: must be one of {sorted(_INTEGRATORS)}, got {self.integrator!r}")


@dataclass(frozen=True, slots=True, eq=False)
class TruthRecord:
    """One row of ground truth for evaluation logs."""

    t: float
    tugs: TugState
    barge: BargeState
    attach_points: np.ndarray
    current_mps: np.ndarray
    wind_mps: np.ndarray
    gps_bias_m: np.ndarray
    """(N, 2) the tugs' true GPS biases (what an estimator would have to learn)."""
    n_incidents: int

    def to_row(self) -> dict[str, Any]:
        """Flat dict of plain lists and floats (JSON- and MCAP-friendly)."""
        return {
            "t": self.t, "tug_xy": self.tugs.position_m.tolist(), "tug_yaw": self.tugs.yaw_rad.tolist(),
            "tug_nu": self.tugs.body_velocity.tolist(), "tug_attached": self.tugs.attached.tolist(),
            "tug_thrust": self.tugs.thrust_n.tolist(), "barge_xy": self.barge.position_m.tolist(),
            "barge_yaw": self.barge.yaw_rad, "barge_nu": self.barge.body_velocity.tolist(),
            "attach_points": [None if np.isnan(p[0]) else p.tolist() for p in self.attach_points],
            "current": self.current_mps.tolist(), "wind": self.wind_mps.tolist(),
            "gps_bias": self.gps_bias_m.tolist(), "n_incidents": self.n_incidents,
        }


class World:
    """The simulated world (mutable). Build with :meth:`create` or ``World(WorldSpec(...))``."""

    def __init__(self, spec: WorldSpec) -> None:
        self.spec = spec
        self.dt = 1.0 / spec.physics_hz
        self.step_count = 0
        p = spec.tug
        n = len(spec.tug_start_poses)
        # RK4 is dynamics.rk4_tugs computed with fewer numpy calls (sitl.tug_rk4)
        self._rk4 = TugRk4(p, n) if spec.integrator == "rk4" else None
        self.n_tugs = n
        self._tp = p
        self._outline = tug_outline(p)
        self._axes = (0.5 * p.length_m, 0.5 * p.beam_m)
        m_rb, m_a = mass_matrices(p)
        self._tug_minv = np.linalg.inv(m_rb + m_a)
        self._tug_m = m_rb + m_a
        poses = np.asarray(spec.tug_start_poses, dtype=float).reshape(n, 3)
        self._s = np.zeros((6, n))
        self._s[:3] = poses.T
        self._prop = np.zeros((n, 2))
        self._alpha = 1.0 - math.exp(-self.dt / p.thruster_time_constant_s)  # thruster_update's lag factor
        self._cmd = np.zeros((n, 2))
        self._b = np.zeros(6)
        self._b[:3] = spec.barge_start_pose
        self._hull = spec.barge.hull
        self._comp = Composite(spec.barge, p)
        self._att = np.zeros(n, dtype=bool)
        self.attachment_changes = 0
        """Count of captures and releases so far (a cheap "did :attr:`attached` change?" test)."""
        self._att_idx = np.zeros(0, dtype=np.intp)
        self._att_pose = np.full((n, 3), np.nan)
        self._att_point = np.full((n, 2), np.nan)
        self._armed = np.ones(n, dtype=bool)
        self._rearm_t = np.full(n, np.inf)  # time re-arm after an impact; inf = only by distance
        self._outside = np.zeros(n, dtype=bool)
        self._any_outside = False
        self._clear_m = -math.inf  # see _contacts
        self._moved_m = 0.0
        self._pairs: set[tuple[int, int]] = set()
        self._pairlist = ct.PairList(2.0 * spec.contact.tug_collision_radius_m + spec.contact.contact_slop_m)
        self._incidents: list[Incident] = []
        ss = np.random.SeedSequence(int(spec.seed))
        r_env, r_gps, r_cmp, r_bgps, r_bcmp = (np.random.Generator(np.random.PCG64(s)) for s in ss.spawn(5))
        self._env = Environment(spec.environment, r_env)
        self._gps = GpsBank(spec.gps, n, r_gps)
        self._cmp = CompassBank(spec.compass, n, r_cmp)
        self._bgps = GpsBank(spec.barge_gps or spec.gps, 1, r_bgps, np.array([BARGE]))
        self._bcmp = CompassBank(spec.barge_compass or spec.compass, 1, r_bcmp, np.array([BARGE]))
        self._broad = self._hull.r_max + self._axes[0] + spec.contact.rearm_distance_m + 0.05
        self._contacts()  # resolve overlapping start poses before anything else
        self._sample()

    @classmethod
    def create(
        cls, *, tug_start_poses: Any, barge_start_pose: Any = (0.0, 0.0, 0.0),
        tug_params: TugModelParams | None = None, barge_params: BargeParams | None = None,
        env_params: EnvironmentParams | None = None, gps_params: GpsParams | None = None,
        compass_params: CompassParams | None = None, contact_params: ContactParams | None = None,
        barge_gps_params: GpsParams | None = None, barge_compass_params: CompassParams | None = None,
        seed: int = 0, physics_hz: float = 100.0, integrator: str = "rk4",
    ) -> World:
        """Keyword constructor; None means the default of each parameter set."""
        poses = np.asarray(tug_start_poses, dtype=float).reshape(-1, 3)
        return cls(WorldSpec(
            tug_start_poses=tuple(map(tuple, poses)), barge_start_pose=tuple(barge_start_pose),
            tug=tug_params or TugModelParams(), barge=barge_params or BargeParams(),
            environment=env_params or EnvironmentParams(), gps=gps_params or GpsParams(),
            compass=compass_params or CompassParams(), contact=contact_params or ContactParams(),
            barge_gps=barge_gps_params, barge_compass=barge_compass_params, seed=seed, physics_hz=physics_hz,
            integrator=integrator,
        ))

    # ------------------------------------------------------------------ inputs
    @property
    def t(self) -> float:
        """Sim time [s] (``step_count * dt``, so it never drifts)."""
        return self.step_count * self.dt

    def set_motor_commands(self, ids: Any, commands: Any) -> None:
        """Set the held commands of tugs ``ids`` (k,) to ``commands`` (k, 2) (left, right)."""
        c = np.asarray(commands, dtype=float).reshape(-1, 2)
        if not np.all(np.isfinite(c)):
            raise ValueError("motor_commands: must be finite")
        self._cmd[np.asarray(ids, dtype=np.intp)] = c

    def step(self, motor_commands: Any = None) -> None:
        """Advance one physics step with ``motor_commands`` (N, 2), or the held commands if None."""
        if motor_commands is not None:
            c = np.asarray(motor_commands, dtype=float)
            if c.shape != (self.n_tugs, 2):
                raise ValueError(f"motor_commands: must have shape ({self.n_tugs}, 2), got {c.shape}")
            if not np.isfinite(c).all():
                raise ValueError("motor_commands: must be finite")
            self._cmd[:] = c
        p, dt, env = self._tp, self.dt, self._env
        # dynamics.thruster_update and propeller_wrench written out (same arithmetic): at small N their
        # numpy calls, not the math, are the cost, and this needs fewer of them
        prop = self._prop
        prop += self._alpha * (np.minimum(np.maximum(self._cmd, -1.0), 1.0) - prop)
        thrust = np.where(prop >= 0.0, p.thrust_forward_max_n, p.thrust_astern_max_n) * prop
        tau = np.zeros((3, self.n_tugs))
        np.add(thrust[:, 0], thrust[:, 1], out=tau[0])
        np.subtract(thrust[:, 1], thrust[:, 0], out=tau[2])
        tau[2] *= p.prop_lateral_offset_m
        windy = bool(env.wind_mps[0] or env.wind_mps[1])
        if windy:
            tau += vessel_wind(env.wind_mps, self._s[2], self._s[3], self._s[4], p)
        if self.n_tugs:
            if self._rk4 is not None:
                self._s = self._rk4.step(self._s, tau, env.current_mps, dt)
            else:
                self._s = semi_implicit_tugs(self._s, tau, env.current_mps, dt, p)
        tau_b = self._comp.map_wrenches(tau[:, self._att_idx].T) if self._att_idx.size else np.zeros(3)
        if windy:
            tau_b += vessel_wind(env.wind_mps, self._b[2], self._b[3], self._b[4], self.spec.barge)
        self._b = self._comp.step(self._b, tau_b, env.current_mps, dt, self.spec.integrator)
        self._follow()
        self.step_count += 1
        self._contacts()
        self._sample()
        env.step(dt)

    def release(self, i: int) -> None:
        """Detach tug ``i`` (no-op if free). It keeps its rigid-body velocity; the magnet re-arms only
        once its bow is ``rearm_distance_m`` clear of the hull."""
        if not self._att[i]:
            return
        self._att[i] = False
        self._att_pose[i] = np.nan
        self._att_point[i] = np.nan
        self._armed[i] = False
        self._rearm_t[i] = np.inf
        self._clear_m = -math.inf
        self._rebuild()  # the barge keeps its velocity: momentum M_old nu = M_new nu + tug's share

    # ------------------------------------------------------------------ outputs
    def tug_state(self) -> TugState:
        s, p = self._s, self._tp
        thrust = np.where(self._prop >= 0.0, p.thrust_forward_max_n, p.thrust_astern_max_n) * self._prop
        return TugState(position_m=s[:2].T.copy(), yaw_rad=_wrap(s[2]), body_velocity=s[3:].T.copy(),
                        velocity_world_mps=self._v_world(), attached=self._att.copy(), thrust_n=thrust)

    def barge_state(self) -> BargeState:
        b = self._b
        c, sn = math.cos(b[2]), math.sin(b[2])
        return BargeState(position_m=b[:2].copy(), yaw_rad=float(_wrap(b[2])), body_velocity=b[3:].copy(),
                          velocity_world_mps=np.array([c * b[3] - sn * b[4], sn * b[3] + c * b[4]]))

    @property
    def attached(self) -> np.ndarray:
        return self._att.copy()

    @property
    def attach_points(self) -> np.ndarray:
        return self._att_point.copy()

    @property
    def attach_poses(self) -> np.ndarray:
        return self._att_pose.copy()

    @property
    def incidents(self) -> list[Incident]:
        return list(self._incidents)

    @property
    def composite_mass_matrix(self) -> np.ndarray:
        """3x3 inertia (with added mass) of the barge plus its attached tugs, barge frame."""
        return self._comp.mass_matrix.copy()

    def sensor_readings(self) -> list:
        """Tug GPS and compass readings that became available since the last call (time order)."""
        t = self.t
        out = self._gps.pop_available(t) + self._cmp.pop_available(t)
        if len(out) > 1:
            out.sort(key=_tug_reading_order)
        return out

    def barge_sensor_readings(self) -> list:
        """The barge tracker's GPS and compass readings that became available since the last call."""
        t = self.t
        out = self._bgps.pop_available(t) + self._bcmp.pop_available(t)
        if len(out) > 1:
            out.sort(key=_barge_reading_order)
        return out

    def truth_record(self) -> TruthRecord:
        return TruthRecord(
            t=self.t, tugs=self.tug_state(), barge=self.barge_state(), attach_points=self._att_point.copy(),
            current_mps=self._env.current_mps.copy(), wind_mps=self._env.wind_mps.copy(),
            gps_bias_m=self._gps.bias.copy(), n_incidents=len(self._incidents),
        )

    # ------------------------------------------------------------------ internals
    def _rebuild(self) -> None:
        self.attachment_changes += 1
        self._att_idx = np.flatnonzero(self._att)
        self._comp.set_attached(self._att_pose[self._att_idx])

    def _follow(self) -> None:
        """Put the attached tugs where the barge carries them (pose and velocity)."""
        idx = self._att_idx
        if not idx.size:
            return
        b, pose = self._b, self._att_pose[idx]
        c, sn = math.cos(b[2]), math.sin(b[2])
        self._s[0, idx] = b[0] + c * pose[:, 0] - sn * pose[:, 1]
        self._s[1, idx] = b[1] + sn * pose[:, 0] + c * pose[:, 1]
        self._s[2, idx] = b[2] + pose[:, 2]
        self._s[3:, idx] = self._comp.tug_velocities(b[3:]).T

    def _sample(self) -> None:
        t, s, b = self.t, self._s, self._b
        if self.n_tugs:
            if self._gps.due(t):
                # world velocity of just the tugs sampled (R(psi) [u, v] in floats: _v_world's complex numpy
                # product would cost ten calls for one or two fixes; it may differ from this in the last bit)
                def vel(i: int, s: np.ndarray = s) -> tuple[float, float]:
                    psi, u, v = s.item(2, i), s.item(3, i), s.item(4, i)
                    c, sn = math.cos(psi), math.sin(psi)
                    return c * u - sn * v, sn * u + c * v
                self._gps.sample(t, s[:2].T, vel)
            if self._cmp.due(t):
                self._cmp.sample(t, s[2], s[5])
        if self._bgps.due(t):
            c, sn = math.cos(b[2]), math.sin(b[2])
            self._bgps.sample(t, b[None, :2], np.array([[c * b[3] - sn * b[4], sn * b[3] + c * b[4]]]))
        if self._bcmp.due(t):
            self._bcmp.sample(t, b[2:3], b[5:6])

    def _contacts(self) -> None:
        """Tug-tug discs, then tug-barge (capture or push out and bounce), then the workspace."""
        n, cp, t = self.n_tugs, self.spec.contact, self.t
        if not n:
            return
        s, b, att = self._s, self._b, self._att
        rho = cp.tug_collision_radius_m
        i, j, d = self._pairlist.pairs(s, self.dt)
        if len(i) or self._pairs:
            over = d < 2.0 * rho
            for a, c, depth in zip(i[over].tolist(), j[over].tolist(), (2.0 * rho - d[over]).tolist()):
                if (a, c) not in self._pairs:
                    self._incidents.append(Incident(t, "tug_collision", (a, c), depth))
            self._pairs = set(zip(i.tolist(), j.tolist()))
            keep = over & ~(att[i] & att[j])
        if len(i) and keep.any():
            self._clear_m = -math.inf  # tugs were pushed: check the hull and the workspace below
            dxy, dnu, dnu_b = ct.pair_response(
                s[:2].T, self._v_world(), s[2], att, i[keep], j[keep], d[keep], cp, self._tug_minv,
                self._comp.m_inv, b[:2], float(b[2]))
            s[:2] += dxy.T
            s[3:] += dnu.T
            b[3:] += dnu_b
            self._follow()
        # Skip the hull and workspace checks while no tug can have reached either: after a check that found
        # every tug free, far from the hull and inside, _clear_m is the smallest margin to either limit, and
        # the tugs' and the barge's centres have since moved at most _moved_m (speeds times dt, the same
        # bound the Verlet pair list uses).
        b = self._b
        self._moved_m += self.dt * (self._pairlist.last_speed + math.hypot(b[3], b[4]))
        if self._moved_m < self._clear_m:
            return
        self._clear_m, self._moved_m = -math.inf, 0.0
        dist = self._barge_contacts(cp, t)  # centre distances before the hull push-out: fine for the workspace
        dmax = dist.max()
        if not self._any_outside and dmax <= cp.workspace_radius_m:
            if not self._att_idx.size and self._armed.all():
                self._clear_m = min(float(dist.min()) - self._broad, cp.workspace_radius_m - float(dmax))
            return  # the usual case: everybody inside, nobody was outside
        out = dist > cp.workspace_radius_m
        new = out & ~self._outside
        if new.any():
            for k in np.flatnonzero(new).tolist():
                self._incidents.append(Incident(t, "workspace_exit", (k,), float(dist[k] - cp.workspace_radius_m)))
        self._outside = out
        self._any_outside = bool(out.any())

    def _v_world(self) -> np.ndarray:
        s = self._s
        w = np.exp(1j * s[2]) * (s[3] + 1j * s[4])
        out = np.empty((self.n_tugs, 2))
        out[:, 0] = w.real
        out[:, 1] = w.imag
        return out

    def _barge_contacts(self, cp: ContactParams, t: float) -> np.ndarray:
        """Capture, impacts and push-out against the hull; returns the tugs' distances to the barge centre."""
        s, b, att, armed = self._s, self._b, self._att, self._armed
        dist = np.hypot(s[0] - b[0], s[1] - b[1])
        if not self._att_idx.size and dist.min() >= self._broad:
            armed.fill(True)  # what the general rule below does when every tug is free and far from the hull
            return dist
        free_near = ~att & (dist < self._broad)
        if not armed.all():
            armed |= ~att & (~free_near | (t >= self._rearm_t))  # far from the hull, or waited long enough
        if not free_near.any():
            return dist
        near = np.flatnonzero(free_near)
        con = ct.barge_contacts(s[:2, near].T, s[2, near], self._outline, self._axes, self._hull, b[:2], float(b[2]),
                                cp.capture_tolerance_m)
        clear = con.bow_distance > cp.rearm_distance_m
        armed[near[clear]] = True
        cb, sb = math.cos(b[2]), math.sin(b[2])
        bv = np.array([cb * b[3] - sb * b[4], sb * b[3] + cb * b[4]])
        vw, xy = self._v_world()[near], s[:2, near].T
        vn_bow = ct.normal_speed(con.bow_point, con.bow_normal, xy, vw, s[5, near], b[:2], bv, float(b[5]))
        cap = armed[near] & (con.bow_distance <= cp.capture_tolerance_m) & (np.abs(vn_bow) <= cp.capture_speed_mps)
        res = ~cap & (con.depth > 0.0)
        if res.any():
            idx = near[res]
            dxy, dnu, dnu_b, approach = ct.barge_response(
                con.subset(res), xy[res], vw[res], s[2, idx], s[5, idx], cp, self._tug_minv, self._comp.m_inv,
                b[:2], bv, float(b[2]), float(b[5]))
            s[:2, idx] += dxy.T
            s[3:, idx] += dnu.T
            b[3:] += dnu_b
            fast = approach > cp.capture_speed_mps
            for k, speed in zip(idx[fast].tolist(), approach[fast].tolist()):
                self._incidents.append(Incident(t, "barge_impact", (k,), speed))
            armed[idx[fast]] = False
            self._rearm_t[idx[fast]] = t + cp.rearm_time_s
        for k in np.flatnonzero(cap).tolist():
            self._capture(int(near[k]), float(con.bow_distance[k]), con.bow_normal[k], con.bow_point[k])
        self._follow()
        return dist

    def _capture(self, i: int, bow_sd: float, bow_n: np.ndarray, bow_pt: np.ndarray) -> None:
        """Attach tug ``i`` with its bow on the hull; momentum of tug + composite is conserved."""
        s, b = self._s, self._b
        s[:2, i] -= bow_sd * bow_n  # the magnet pulls the bow onto the hull (<= capture tolerance)
        cb, sb = math.cos(b[2]), math.sin(b[2])
        dx, dy = s[0, i] - b[0], s[1, i] - b[1]
        pose = np.array([cb * dx + sb * dy, cb * dy - sb * dx, float(_wrap(s[2, i] - b[2]))])
        h = self._comp.momentum(b[3:]) + self._comp.tug_momentum(pose, s[3:, i])
        bx, by = bow_pt[0] - bow_sd * bow_n[0] - b[0], bow_pt[1] - bow_sd * bow_n[1] - b[1]
        self._att[i] = True
        self._att_pose[i] = pose
        self._att_point[i] = (cb * bx + sb * by, cb * by - sb * bx)
        self._rearm_t[i] = np.inf
        self._rebuild()
        b[3:] = self._comp.m_inv @ h
