"""Barge: a 3-DOF rigid body with the controller's hull polygon; with its attached tugs, one rigid body.

PURE: no clock, no randomness, no I/O.

Frames: the barge body frame is the one the controller uses (``tugswarm.core.geometry.Hull``): origin at
the centre of mass, x forward, y to port; world ENU as everywhere in the SITL.

Barge model (no published set for a 2 m flat barge exists, reference notes A2(d)); the defaults of
:meth:`BargeParams.flat_box` combine the two public recipes:

* shoeboxpy ``model3dof.py``: mass ``rho Cb L B T``, ``I_z = m (L^2 + B^2) / 12``, surge added mass 0.1 m,
  linear damping 0.05 diag(m, m, I_z) [N s/m, N m s];
* Clarke et al. (1983) as coded in PVS ``models.clarke83``: sway added mass
  ``-Y_vdot = S (1 + 0.16 Cb B/T - 5.1 (B/L)^2) 0.5 rho L^3`` and yaw added inertia
  ``-N_rdot = S (1/12 + 0.017 Cb B/T - 0.33 B/L) 0.5 rho L^5`` with ``S = pi (T/L)^2``. This is the tuning
  the reference asks for: shoeboxpy's 0.2 m sway added mass is low for a flat box; Clarke gives 0.34 m
  here (Otter 1.5 m_hull, Tito Neri ~3 m). The Y_rdot / N_vdot couplings are dropped: a box is
  fore-aft symmetric, so they vanish by symmetry. B/T = 7 is outside Clarke's regression range
  (UNCONFIRMED validity; the order of magnitude agrees with 2-D strip theory of a flat plate);
* quadratic drag added by us (a barge at 0.1-0.5 m/s is in the quadratic regime): surge
  ``0.5 rho Cd_x B T`` with a blunt-box Cd_x = 1.0 (an assumption), sway ``0.5 rho Cd_y L T`` with Hoerner's
  2-D cross-flow Cd_y (PVS ``gnc.Hoerner``, 0.58 at B/2T = 3.5), yaw the strip integral of the same
  cross-flow, ``0.5 rho Cd_y T L^4 / 32``.

Default (2.0 m x 0.7 m hull of ``configs/demo.toml``, draft 0.10 m, Cb 0.9): m = 129.2 kg,
I_z = 48.3 kg m^2, added mass (12.9 kg, 44.5 kg, 9.65 kg m^2), M = diag(142.1 kg, 173.7 kg, 58.0 kg m^2);
damping linear (6.46, 6.46 N s/m, 2.42 N m s), quadratic (35.9, 59.6 N s^2/m^2, 14.9 N m s^2). One
default tug pushing at full thrust moves it at 0.23 m/s, six at 0.59 m/s; its current-drift time
constant (linear damping only, at low relative speed) is 22 s.

Barge + attached tugs (:class:`Composite`): a captured tug rides rigidly at a body-frame pose
``(x_a, y_a, phi_a)``, so the pair is one rigid body whose generalized velocity is the barge's ``nu_b``.
Tug ``i``'s body velocity is ``nu_i = T_i nu_b`` with

    T_i = [[ c, s, x_a s - y_a c], [-s, c, x_a c + y_a s], [0, 0, 1]],   c, s = cos, sin(phi_a)

so the kinetic energy gives ``M = M_barge + sum T_i^T M_tug T_i`` (done separately for M_RB and M_A), the
attached tugs' propeller thrust, wind and hull damping enter as ``T_i^T tau_i`` (forces and moments at
their attach points), and Coriolis comes from the same 3-DOF Kirchhoff form as the tugs' with the full
symmetric composite ``M``: ``C(nu) nu = [-r h2, r h1, u h2 - v h1]``, ``h = M nu``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from sitl.dynamics import RHO_WATER, TugModelParams, mass_matrices
from tugswarm.core.geometry import Hull

__all__ = ["BargeParams", "BargeState", "Composite", "hoerner_cd", "transform_rows"]

# Hoerner's 2-D cross-flow drag coefficient against B/2T, as digitised in PVS gnc.Hoerner.
_HOERNER_X = (0.0109, 0.1766, 0.3530, 0.4519, 0.4728, 0.4929, 0.4933, 0.5585, 0.6464, 0.8336,
              0.9880, 1.3081, 1.6392, 1.8600, 2.3129, 2.6000, 3.0088, 3.4508, 3.7379, 4.0031)
_HOERNER_CD = (1.9661, 1.9657, 1.8976, 1.7872, 1.5837, 1.2786, 1.2108, 1.0836, 0.9986, 0.8796,
               0.8284, 0.7599, 0.6914, 0.6571, 0.6307, 0.5962, 0.5868, 0.5859, 0.5599, 0.5593)


def hoerner_cd(beam_m: float, draft_m: float) -> float:
    """Hoerner's 2-D cross-flow drag coefficient for a section of beam B and draft T."""
    return float(np.interp(beam_m / (2.0 * draft_m), _HOERNER_X, _HOERNER_CD))


def _flat_box(hull: Hull, draft_m: float, block_coefficient: float, freeboard_m: float) -> dict[str, float]:
    lo, hi = hull.vertices.min(axis=0), hull.vertices.max(axis=0)
    length, beam = float(hi[0] - lo[0]), float(hi[1] - lo[1])
    t, cb, rho = draft_m, block_coefficient, RHO_WATER
    m = rho * cb * length * beam * t
    iz = m * (length**2 + beam**2) / 12.0
    s = math.pi * (t / length) ** 2
    a22 = s * (1.0 + 0.16 * cb * beam / t - 5.1 * (beam / length) ** 2) * 0.5 * rho * length**3
    a33 = s * (1.0 / 12.0 + 0.017 * cb * beam / t - 0.33 * beam / length) * 0.5 * rho * length**5
    cd_y = hoerner_cd(beam, t)
    return {
        "length_m": length, "beam_m": beam, "draft_m": t, "mass_kg": m, "inertia_z_kgm2": iz,
        "added_mass_surge_kg": 0.1 * m, "added_mass_sway_kg": max(a22, 0.0),
        "added_inertia_yaw_kgm2": max(a33, 0.0),
        "surge_lin_nspm": 0.05 * m, "sway_lin_nspm": 0.05 * m, "yaw_lin_nms": 0.05 * iz,
        "surge_quad_ns2pm2": 0.5 * rho * 1.0 * beam * t,
        "sway_quad_ns2pm2": 0.5 * rho * cd_y * length * t,
        "yaw_quad_nms2": 0.5 * rho * cd_y * t * length**4 / 32.0,
        "windage_frontal_m2": beam * freeboard_m, "windage_lateral_m2": length * freeboard_m,
    }


def _default_hull() -> Hull:
    return Hull.rectangle(2.0, 0.7)


_B = _flat_box(_default_hull(), 0.10, 0.9, 0.05)


@dataclass(frozen=True, slots=True)
class BargeParams:
    """The barge: hull (body frame, origin = centre of mass), mass, inertia, added mass, damping, windage.

    Damping coefficients are positive magnitudes. Defaults: :meth:`flat_box` of the 2.0 m x 0.7 m hull.

    Raises:
        ValueError: naming the field when a value is not finite, negative or zero where it must not be.
    """

    hull: Hull = field(default_factory=_default_hull)
    length_m: float = _B["length_m"]
    beam_m: float = _B["beam_m"]
    draft_m: float = _B["draft_m"]
    mass_kg: float = _B["mass_kg"]
    inertia_z_kgm2: float = _B["inertia_z_kgm2"]
    added_mass_surge_kg: float = _B["added_mass_surge_kg"]
    added_mass_sway_kg: float = _B["added_mass_sway_kg"]
    added_inertia_yaw_kgm2: float = _B["added_inertia_yaw_kgm2"]
    surge_lin_nspm: float = _B["surge_lin_nspm"]
    surge_quad_ns2pm2: float = _B["surge_quad_ns2pm2"]
    sway_lin_nspm: float = _B["sway_lin_nspm"]
    sway_quad_ns2pm2: float = _B["sway_quad_ns2pm2"]
    yaw_lin_nms: float = _B["yaw_lin_nms"]
    yaw_quad_nms2: float = _B["yaw_quad_nms2"]
    windage_frontal_m2: float = _B["windage_frontal_m2"]
    windage_lateral_m2: float = _B["windage_lateral_m2"]
    wind_cx: float = 0.7
    wind_cy: float = 0.8
    wind_cn: float = 0.0
    """A fore-aft symmetric box has no wind yaw moment about its centre (to first order)."""

    def __post_init__(self) -> None:
        if not isinstance(self.hull, Hull):
            raise ValueError(f"hull: must be a tugswarm.core.geometry.Hull, got {type(self.hull).__name__}")
        for f in fields(self):
            if f.name == "hull":
                continue
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{f.name}: must be finite and >= 0, got {value}")
        for name in ("length_m", "mass_kg", "inertia_z_kgm2"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")

    @classmethod
    def flat_box(
        cls, hull: Hull | None = None, *, draft_m: float = 0.10, block_coefficient: float = 0.9,
        freeboard_m: float = 0.05,
    ) -> BargeParams:
        """Flat-bottomed barge of the hull's bounding length and beam (shoeboxpy + Clarke recipe).

        Raises:
            ValueError: naming the argument when it is out of range.
        """
        hull = hull if hull is not None else _default_hull()
        if not 0.005 <= draft_m <= 1.0:
            raise ValueError(f"draft_m: must be in 0.005..1 m, got {draft_m}")
        if not 0.3 <= block_coefficient <= 1.0:
            raise ValueError(f"block_coefficient: must be in 0.3..1, got {block_coefficient}")
        if not 0.0 <= freeboard_m <= 2.0:
            raise ValueError(f"freeboard_m: must be in 0..2 m, got {freeboard_m}")
        return cls(hull=hull, **_flat_box(hull, draft_m, block_coefficient, freeboard_m))

    def mass_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(M_RB, M_A)`` of the barge alone about its centre of mass (3x3, diagonal)."""
        return (np.diag([self.mass_kg, self.mass_kg, self.inertia_z_kgm2]),
                np.diag([self.added_mass_surge_kg, self.added_mass_sway_kg, self.added_inertia_yaw_kgm2]))


@dataclass(frozen=True, slots=True, eq=False)
class BargeState:
    """Ground truth of the barge."""

    position_m: np.ndarray
    yaw_rad: float
    body_velocity: np.ndarray
    velocity_world_mps: np.ndarray


def transform_rows(poses: np.ndarray) -> np.ndarray:
    """``T_i`` (k, 3, 3) mapping the barge body velocity to attached tug ``i``'s body velocity.

    Args:
        poses: (k, 3) attach poses ``[x_a, y_a, phi_a]`` of the tugs' body origins in the barge frame.
    """
    x, y, phi = poses[:, 0], poses[:, 1], poses[:, 2]
    c, s = np.cos(phi), np.sin(phi)
    t = np.zeros((len(poses), 3, 3))
    t[:, 0, 0], t[:, 0, 1], t[:, 0, 2] = c, s, x * s - y * c
    t[:, 1, 0], t[:, 1, 1], t[:, 1, 2] = -s, c, x * c + y * s
    t[:, 2, 2] = 1.0
    return t


class Composite:
    """The barge and its attached tugs as one rigid body (mutable: attachments change).

    Args:
        barge: barge parameters.
        tug: tug parameters (shared by all tugs).
    """

    __slots__ = ("barge", "tug", "poses", "T", "m_rb", "m_a", "m_inv", "_tug_m", "_tug_d", "_f")

    def __init__(self, barge: BargeParams, tug: TugModelParams) -> None:
        self.barge, self.tug = barge, tug
        self._tug_m = mass_matrices(tug)
        self._tug_d = (np.array([tug.surge_lin_nspm, tug.sway_lin_nspm, tug.yaw_lin_nms]),
                       np.array([tug.surge_quad_ns2pm2, tug.sway_quad_ns2pm2, tug.yaw_quad_nms2]))
        self.set_attached(np.zeros((0, 3)))

    def set_attached(self, poses: np.ndarray) -> None:
        """Set the attach poses (k, 3) of the attached tugs, in the world's tug order."""
        self.poses = np.array(poses, dtype=float).reshape(-1, 3)
        self.T = transform_rows(self.poses)
        m_rb, m_a = self.barge.mass_matrices()
        tt = np.transpose(self.T, (0, 2, 1))
        self.m_rb = m_rb + np.einsum("kij,jl,klm->im", tt, self._tug_m[0], self.T)
        self.m_a = m_a + np.einsum("kij,jl,klm->im", tt, self._tug_m[1], self.T)
        self.m_inv = np.linalg.inv(self.m_rb + self.m_a)
        # plain floats for the derivative: indexing numpy scalars costs more than the arithmetic
        self._f = (tuple(map(float, self.m_rb.ravel())), tuple(map(float, self.m_a.ravel())),
                   tuple(map(float, self.m_inv.ravel())))

    @property
    def mass_matrix(self) -> np.ndarray:
        """Total 3x3 inertia (rigid body + added mass) about the barge's centre of mass."""
        return self.m_rb + self.m_a

    def map_wrenches(self, tau_tugs: np.ndarray) -> np.ndarray:
        """Sum of ``T_i^T tau_i`` over attached tugs: (k, 3) tug-frame wrenches -> (3,) barge wrench."""
        if len(tau_tugs) == 0:
            return np.zeros(3)
        return np.einsum("kji,kj->i", self.T, tau_tugs)

    def tug_velocities(self, nu_b: np.ndarray) -> np.ndarray:
        """(k, 3) body velocities of the attached tugs for barge body velocity ``nu_b`` (3,)."""
        return self.T @ nu_b

    def momentum(self, nu_b: np.ndarray) -> np.ndarray:
        """Generalized momentum ``M nu_b`` (3,) of the composite in the barge frame."""
        return self.mass_matrix @ nu_b

    def tug_momentum(self, pose: np.ndarray, nu_tug: np.ndarray) -> np.ndarray:
        """A free tug's momentum ``T^T M_tug nu_tug`` expressed at the barge origin (for capture)."""
        t = transform_rows(np.asarray(pose, dtype=float).reshape(1, 3))[0]
        return t.T @ ((self._tug_m[0] + self._tug_m[1]) @ nu_tug)

    def derivative(self, s: np.ndarray, tau: np.ndarray, current: np.ndarray) -> np.ndarray:
        """Derivative of the barge state ``s`` (6,) ``[x, y, psi, u, v, r]`` under body wrench ``tau`` (3,)."""
        b = self.barge
        psi, u, v, r = float(s[2]), float(s[3]), float(s[4]), float(s[5])
        c, sn = math.cos(psi), math.sin(psi)
        cx, cy = float(current[0]), float(current[1])
        ucb, vcb = c * cx + sn * cy, c * cy - sn * cx
        ur, vr = u - ucb, v - vcb
        (r00, r01, r02, r10, r11, r12, _, _, _), ma, mi = self._f
        h1 = r00 * u + r01 * v + r02 * r
        h2 = r10 * u + r11 * v + r12 * r
        a1 = ma[0] * ur + ma[1] * vr + ma[2] * r
        a2 = ma[3] * ur + ma[4] * vr + ma[5] * r
        ncd0, ncd1 = r * vcb, -r * ucb  # nu_c_dot for a current fixed in the world
        f0 = float(tau[0]) + r * (h2 + a2) - (b.surge_lin_nspm + b.surge_quad_ns2pm2 * abs(ur)) * ur \
            + ma[0] * ncd0 + ma[1] * ncd1
        f1 = float(tau[1]) - r * (h1 + a1) - (b.sway_lin_nspm + b.sway_quad_ns2pm2 * abs(vr)) * vr \
            + ma[3] * ncd0 + ma[4] * ncd1
        f2 = float(tau[2]) - (u * h2 - v * h1) - (ur * a2 - vr * a1) \
            - (b.yaw_lin_nms + b.yaw_quad_nms2 * abs(r)) * r + ma[6] * ncd0 + ma[7] * ncd1
        if len(self.poses):
            t = self.T  # attached tugs' hull damping at their own relative velocities
            rel = t[:, :, 0] * ur + t[:, :, 1] * vr + t[:, :, 2] * r  # (k, 3)
            dl, dq = self._tug_d
            f = np.einsum("kji,kj->i", t, (dl + dq * np.abs(rel)) * rel)
            f0, f1, f2 = f0 - float(f[0]), f1 - float(f[1]), f2 - float(f[2])
        return np.array([
            c * u - sn * v, sn * u + c * v, r,
            mi[0] * f0 + mi[1] * f1 + mi[2] * f2,
            mi[3] * f0 + mi[4] * f1 + mi[5] * f2,
            mi[6] * f0 + mi[7] * f1 + mi[8] * f2,
        ])

    def step(self, s: np.ndarray, tau: np.ndarray, current: np.ndarray, dt: float, method: str) -> np.ndarray:
        """One step with ``method`` ``"rk4"`` or ``"semi_implicit"``; a body at rest with no wrench and no
        current stays exactly at rest (the ODE's fixed point), so that case costs nothing."""
        if not (s[3] or s[4] or s[5] or tau[0] or tau[1] or tau[2] or current[0] or current[1]):
            return s
        if method == "rk4":
            return self.rk4(s, tau, current, dt)
        out = s.copy()
        out[3:] += dt * self.derivative(s, tau, current)[3:]
        c, sn = math.cos(s[2]), math.sin(s[2])
        out[0] += dt * (c * out[3] - sn * out[4])
        out[1] += dt * (sn * out[3] + c * out[4])
        out[2] += dt * out[5]
        return out

    def rk4(self, s: np.ndarray, tau: np.ndarray, current: np.ndarray, dt: float) -> np.ndarray:
        """One RK4 step of :meth:`derivative` (wrench and current held over the step)."""
        k1 = self.derivative(s, tau, current)
        k2 = self.derivative(s + 0.5 * dt * k1, tau, current)
        k3 = self.derivative(s + 0.5 * dt * k2, tau, current)
        k4 = self.derivative(s + dt * k3, tau, current)
        return s + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
