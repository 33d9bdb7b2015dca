"""Tug model: Fossen 3-DOF (surge, sway, yaw) with twin fixed stern propellers, vectorised over tugs.

PURE: no clock, no randomness, no I/O. Every function takes arrays for ``N`` tugs at once; nothing in
the step path loops over tugs in Python.

Frames and units: world ENU (x east, y north, yaw ``psi`` counter-clockwise from +x, radians); body
frame x forward, y to port (left), ``r`` counter-clockwise. The body origin (CO) is the hull's
geometric centre; the centre of gravity sits ``x_g_m`` ahead of it (Otter data). State rows
``[x, y, psi, u, v, r]``.

Equations (Fossen 2021, as coded in PVS ``otter.py`` / MSS ``otter.m``; reference notes A1):

    eta_dot = R(psi) nu
    (M_RB + M_A) nu_dot = tau_prop + tau_wind - C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r + M_A nu_c_dot
    nu_r = nu - nu_c,   nu_c = R(psi)^T v_current,   nu_c_dot = [r v_c, -r u_c, 0]

with the 3-DOF ``m2c`` Coriolis form ``C(nu) nu = [-r h2, r h1, u h2 - v h1]``, ``h = M nu``, applied to
M_RB with ``nu`` and to M_A with ``nu_r``, and modulus damping ``D(nu_r) nu_r = [(X_u + X_uu|u_r|) u_r,
(Y_v + Y_vv|v_r|) v_r, (N_r + N_rr|r|) r]``. The ``M_A nu_c_dot`` term comes from writing the added-mass
inertia on the relative acceleration (``M_A nu_r_dot``): with it a tug drifting in a uniform current ends
exactly at the current velocity, rotating or not.

Propellers: two fixed stern props at ``y = +-prop_lateral_offset_m`` (left = port = +y). A command
``c`` in [-1, 1] (saturated) drives a first-order lag ``a_dot = (c - a) / T_n`` (PVS/MSS propeller
dynamics, T_n = 0.1 s at the Otter's scale), and thrust is ``a * thrust_forward_max_n`` ahead,
``a * thrust_astern_max_n`` astern: linear in the command, the curve ArduPilot assumes with
MOT_THST_EXPO = 0, with the Otter's measured ahead/astern bollard ratio 66.7/119.7. Yaw moment
``N = l (T_right - T_left)``: more right thrust turns counter-clockwise (to port), as skid steering does.

Parameters (:meth:`TugModelParams.froude_scaled_otter`): the Maritime Robotics Otter USV (L = 2.0 m) of
the Python Vehicle Simulator / MSS [PVS ``vehicles/otter.py``, MSS ``CRAFT/USV/models/otter.m``],
Froude-scaled by ``lam = L_tug / 2.0``: lengths x lam, masses and forces x lam^3, inertias x lam^5,
times and speeds x sqrt(lam), angular rates / sqrt(lam) (ITTC 7.5-02 Froude scaling). Otter data used:
m = 55 + 25 kg payload, CG 0.153 m ahead of the CO, I_z(CG) = 15.10 kg m^2, added mass X_udot = -0.1 m_hull,
Y_vdot = -1.5 m_hull, N_rdot = -1.7 I_z(CG); X_u sized so full bollard thrust gives U_max = 3.086 m/s;
Y_v = -M22 / T_sway and N_r = -M33 / T_yaw with T = 1 s; nonlinear yaw damping N_r (1 + 10 |r|) r; per
prop 119.7 N ahead and 66.7 N astern at y = +-0.395 m; draft 0.195 m; T_n = 0.1 s.
Our choices, not the Otter's: the surge drag at U_max is split half linear, half quadratic
(``surge_quadratic_share``; the Otter is all linear, but a small hull's drag is mostly quadratic at speed
and Reynolds effects do not Froude-scale), and the Otter's strip-theory cross-flow drag is replaced by a
quadratic sway term ``0.5 rho Cd L T |v_r| v_r`` with Hoerner's 2-D Cd = 1.0 at the pontoon's B/2T = 0.64
(PVS ``gnc.Hoerner``). Windage height 0.15 L is a guess (no published Otter windage area).

Derived numbers for the default 0.5 m tug (lam = 0.25; :func:`derived_numbers` recomputes them, the
turning figures are from a 10 s run of this model):

    mass 1.25 kg (M11 = 1.336 kg, M22 = 2.539 kg, M33 = 0.0416 kg m^2), beam 0.27 m, draft 4.9 cm
    bollard thrust 1.870 N per prop ahead, 1.042 N astern; 3.74 N (0.38 kgf) for the pair ahead
    terminal speed 1.543 m/s ahead (both props full), 1.031 m/s astern
    surge time constant at full speed M11 / (dDrag/du) = 0.37 s; thruster lag T_n = 0.05 s
    pivot turn (left full astern, right matched ahead, no net surge force): 0.61 rad/s = 35 deg/s
    full differential (left -1, right +1): 0.77 rad/s = 44 deg/s while creeping ahead at 0.45 m/s
    left 0.5, right 1.0: 0.73 rad/s at 1.18 m/s, a turning radius of 1.6 m

Cross-check against the TU Delft Tito Neri model tug (L = 0.97 m, m = 16.9 kg, two ~3.2 N thrusters,
u_max ~ 1 m/s; Haseltalab & Negenborn 2019, reference A2(c)): the Otter Froude-scaled to 0.97 m would
weigh 9.1 kg with 2 x 14 N of thrust and reach 2.1 m/s, so the Otter-derived tug is about half as heavy
and four times as powerful per kilogram as the Tito Neri (whose sway added mass, 49 kg = 2.9 m, is also
far larger than the Otter's 1.03 m). The model is a sprightly catamaran-like tug, not a heavy harbour
tug; pass ``thrust_scale`` < 1 to :meth:`froude_scaled_otter` for a Tito-Neri-like thrust-to-mass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = [
    "TugModelParams",
    "TugState",
    "derived_numbers",
    "thruster_update",
    "propeller_wrench",
    "tug_derivative",
    "rk4_tugs",
    "semi_implicit_tugs",
    "nu_derivative",
    "coeffs",
    "mass_matrices",
    "tug_outline",
]

RHO_WATER = 1025.0  # kg/m^3, as in PVS clarke83 / MSS
_OTTER_L = 2.0


def _otter_scaled(length_m: float, surge_quadratic_share: float, thrust_scale: float) -> dict[str, float]:
    """The Otter USV's 3-DOF data Froude-scaled to ``length_m`` (see the module docstring for sources)."""
    lam = length_m / _OTTER_L
    l3, l5, ts = lam**3, lam**5, math.sqrt(lam)
    m_hull, m_pay = 55.0, 25.0
    m = m_hull + m_pay
    x_g = (m_hull * 0.2 + m_pay * 0.05) / m  # combined CG ahead of the CO: 0.153 m
    iz_cg = 15.10  # kg m^2, PVS Ig[2,2] with the payload (reference A2(a), derived)
    a11, a22, a33 = 0.1 * m_hull, 1.5 * m_hull, 1.7 * iz_cg
    u_max = 6 * 0.5144  # 6 kn
    t_fwd, t_rev = 119.7, 66.7  # N per propeller at n_max / n_min (PVS k_pos, k_neg)
    draft = 0.195  # m with the 25 kg payload
    m22 = (m + a22) * l3
    m33 = (iz_cg + m * x_g**2 + a33) * l5
    t_sway = t_yaw = 1.0 * ts
    u_s = u_max * ts
    thrust_f = t_fwd * l3 * thrust_scale
    drag_at_umax = 2.0 * thrust_f  # both props full ahead balance drag at U_max
    nr = m33 / t_yaw
    return {
        "length_m": length_m,
        "beam_m": 1.08 * lam,
        "draft_m": draft * lam,
        "mass_kg": m * l3,
        "x_g_m": x_g * lam,
        "inertia_z_cg_kgm2": iz_cg * l5,
        "added_mass_surge_kg": a11 * l3,
        "added_mass_sway_kg": a22 * l3,
        "added_inertia_yaw_kgm2": a33 * l5,
        "surge_lin_nspm": (1.0 - surge_quadratic_share) * drag_at_umax / u_s,
        "surge_quad_ns2pm2": surge_quadratic_share * drag_at_umax / u_s**2,
        "sway_lin_nspm": m22 / t_sway,
        "sway_quad_ns2pm2": 0.5 * RHO_WATER * 1.0 * length_m * draft * lam,
        "yaw_lin_nms": nr,
        "yaw_quad_nms2": 10.0 * ts * nr,  # Otter N_r (1 + 10|r|) r; the 10 s scales as time
        "thrust_forward_max_n": thrust_f,
        "thrust_astern_max_n": t_rev * l3 * thrust_scale,
        "prop_lateral_offset_m": 0.395 * lam,
        "thruster_time_constant_s": 0.1 * ts,
        "windage_frontal_m2": 1.08 * lam * 0.15 * length_m,
        "windage_lateral_m2": length_m * 0.15 * length_m,
    }


_D = _otter_scaled(0.5, 0.5, 1.0)


@dataclass(frozen=True, slots=True)
class TugModelParams:
    """Physical parameters of one tug (all tugs of a world share them). Defaults: the 0.5 m Otter.

    Damping coefficients are magnitudes (positive); the equations apply them with a minus sign.

    Raises:
        ValueError: naming the field, when a value is not finite or out of its range.
    """

    length_m: float = _D["length_m"]
    beam_m: float = _D["beam_m"]
    draft_m: float = _D["draft_m"]
    mass_kg: float = _D["mass_kg"]
    x_g_m: float = _D["x_g_m"]
    """Centre of gravity ahead of the body origin (the hull centre) [m]."""
    inertia_z_cg_kgm2: float = _D["inertia_z_cg_kgm2"]
    added_mass_surge_kg: float = _D["added_mass_surge_kg"]
    added_mass_sway_kg: float = _D["added_mass_sway_kg"]
    added_inertia_yaw_kgm2: float = _D["added_inertia_yaw_kgm2"]
    surge_lin_nspm: float = _D["surge_lin_nspm"]
    surge_quad_ns2pm2: float = _D["surge_quad_ns2pm2"]
    sway_lin_nspm: float = _D["sway_lin_nspm"]
    sway_quad_ns2pm2: float = _D["sway_quad_ns2pm2"]
    yaw_lin_nms: float = _D["yaw_lin_nms"]
    yaw_quad_nms2: float = _D["yaw_quad_nms2"]
    thrust_forward_max_n: float = _D["thrust_forward_max_n"]
    """Per propeller, full ahead (bollard) [N]."""
    thrust_astern_max_n: float = _D["thrust_astern_max_n"]
    """Per propeller, full astern, as a positive magnitude [N]."""
    prop_lateral_offset_m: float = _D["prop_lateral_offset_m"]
    thruster_time_constant_s: float = _D["thruster_time_constant_s"]
    windage_frontal_m2: float = _D["windage_frontal_m2"]
    windage_lateral_m2: float = _D["windage_lateral_m2"]
    wind_cx: float = 0.7
    wind_cy: float = 0.8
    wind_cn: float = 0.1
    """Wind coefficients of ``C_X = -cx cos g, C_Y = -cy sin g, C_N = cn sin 2g`` (g: angle the relative
    wind comes from, CCW from the bow). Ranges as commonly quoted from Fossen's handbook (UNCONFIRMED)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise ValueError(f"{f.name}: must be finite, got {value}")
            if f.name != "x_g_m" and value < 0.0:
                raise ValueError(f"{f.name}: must be >= 0, got {value}")
        for name in ("length_m", "beam_m", "mass_kg", "inertia_z_cg_kgm2", "thrust_forward_max_n",
                     "thruster_time_constant_s", "prop_lateral_offset_m"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")
        if abs(self.x_g_m) >= 0.5 * self.length_m:
            raise ValueError(f"x_g_m: must lie inside the hull (|x_g| < length/2), got {self.x_g_m}")

    @classmethod
    def froude_scaled_otter(
        cls, length_m: float = 0.5, *, surge_quadratic_share: float = 0.5, thrust_scale: float = 1.0
    ) -> TugModelParams:
        """The Otter USV Froude-scaled to a tug of ``length_m`` (0.2..2 m).

        Args:
            length_m: tug length [m]; ``lam = length_m / 2.0``.
            surge_quadratic_share: share of the surge drag at full speed that is quadratic (0..1).
            thrust_scale: multiplies both bollard thrusts (1 = Otter); the surge damping is resized with
                it, so the terminal speed stays the Froude-scaled U_max.

        Raises:
            ValueError: naming the argument when it is out of range.
        """
        if not 0.2 <= length_m <= 2.0:
            raise ValueError(f"length_m: must be in 0.2..2.0 m, got {length_m}")
        if not 0.0 <= surge_quadratic_share <= 1.0:
            raise ValueError(f"surge_quadratic_share: must be in 0..1, got {surge_quadratic_share}")
        if not 0.0 < thrust_scale <= 10.0:
            raise ValueError(f"thrust_scale: must be in (0, 10], got {thrust_scale}")
        return cls(**_otter_scaled(float(length_m), surge_quadratic_share, thrust_scale))


@dataclass(frozen=True, slots=True, eq=False)
class TugState:
    """Ground truth of all tugs (copies; row i = tug i)."""

    position_m: np.ndarray
    yaw_rad: np.ndarray
    body_velocity: np.ndarray
    """(N, 3) ``[u, v, r]``."""
    velocity_world_mps: np.ndarray
    attached: np.ndarray
    thrust_n: np.ndarray
    """(N, 2) left/right propeller thrust now (after lag; negative astern)."""


def mass_matrices(p: TugModelParams) -> tuple[np.ndarray, np.ndarray]:
    """``(M_RB, M_A)`` about the body origin (3x3 each): CG offset gives the M23 = m x_g coupling."""
    m, xg = p.mass_kg, p.x_g_m
    m_rb = np.array([[m, 0.0, 0.0], [0.0, m, m * xg], [0.0, m * xg, p.inertia_z_cg_kgm2 + m * xg * xg]])
    m_a = np.diag([p.added_mass_surge_kg, p.added_mass_sway_kg, p.added_inertia_yaw_kgm2])
    return m_rb, m_a


def derived_numbers(p: TugModelParams) -> dict[str, float]:
    """Analytic steady states of the model (used by the docstring, the report and the tests).

    Terminal speeds solve ``X_u u + X_uu u^2 = T``; the pivot rate solves ``N_r r + N_rr r^2 = N`` with
    left full astern and right matched ahead (zero net surge force, so the balance is exact when x_g = 0).
    """
    def root(lin: float, quad: float, force: float) -> float:
        if quad == 0.0:
            return force / lin
        return (-lin + math.sqrt(lin * lin + 4.0 * quad * force)) / (2.0 * quad)

    t_f, t_r, l = p.thrust_forward_max_n, p.thrust_astern_max_n, p.prop_lateral_offset_m
    u_fwd = root(p.surge_lin_nspm, p.surge_quad_ns2pm2, 2.0 * t_f)
    m_rb, m_a = mass_matrices(p)
    return {
        "mass_kg": p.mass_kg,
        "length_m": p.length_m,
        "bollard_thrust_pair_n": 2.0 * t_f,
        "astern_thrust_pair_n": 2.0 * t_r,
        "terminal_speed_mps": u_fwd,
        "terminal_speed_astern_mps": root(p.surge_lin_nspm, p.surge_quad_ns2pm2, 2.0 * t_r),
        "surge_time_constant_s": (m_rb[0, 0] + m_a[0, 0]) / (p.surge_lin_nspm + 2.0 * p.surge_quad_ns2pm2 * u_fwd),
        "pivot_yaw_rate_rps": root(p.yaw_lin_nms, p.yaw_quad_nms2, 2.0 * l * t_r),
        "m11_kg": m_rb[0, 0] + m_a[0, 0],
        "m22_kg": m_rb[1, 1] + m_a[1, 1],
        "m33_kgm2": m_rb[2, 2] + m_a[2, 2],
    }


def thruster_update(state: np.ndarray, command: np.ndarray, dt: float, p: TugModelParams) -> np.ndarray:
    """Advance the normalised propeller states (N, 2) one step towards the saturated commands.

    Exact discretisation of ``a_dot = (c - a) / T_n`` for a command held over the step (stable at any dt).
    """
    alpha = 1.0 - math.exp(-dt / p.thruster_time_constant_s)
    return state + alpha * (np.asarray(command).clip(-1.0, 1.0) - state)


def propeller_wrench(state: np.ndarray, p: TugModelParams) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame surge force and yaw moment ``(X (N,), N (N,))`` of the props; columns left, right."""
    thrust = np.where(state >= 0.0, p.thrust_forward_max_n, p.thrust_astern_max_n) * state
    return thrust.sum(axis=1), p.prop_lateral_offset_m * (thrust[:, 1] - thrust[:, 0])


_VRU = np.array([1, 2, 0])  # rows v, r, u of nu
_VRUR = np.array([4, 3])  # rows v_r, u_r of the monomial matrix


def _monomial_matrix(p: TugModelParams) -> np.ndarray:
    """``A`` (3, 17) with ``nu_dot = A @ F``, ``F`` the monomials built in :func:`nu_derivative`.

    The right-hand side ``tau - D(nu_r) nu_r - C_RB(nu) nu - C_A(nu_r) nu_r + M_A nu_c_dot`` expands to
    (m2c form, ``h = M nu``; ``u h2 - v h1 = m x_g u r`` and ``u_r h_A2 - v_r h_A1 = (A22 - A11) u_r v_r``):

        f0 = X - X_u u_r - X_uu |u_r| u_r + m r v + m x_g r^2 + A22 r v_r + A11 r v_c
        f1 = Y - Y_v v_r - Y_vv |v_r| v_r - m r u - A11 r u_r - A22 r u_c
        f2 = N - N_r r - N_rr |r| r - m x_g u r - (A22 - A11) u_r v_r

    so one constant matrix times a monomial stack replaces ~40 small array operations by ~12.
    """
    m, mxg = p.mass_kg, p.mass_kg * p.x_g_m
    a11, a22 = p.added_mass_surge_kg, p.added_mass_sway_kg
    cf = np.zeros((3, 17))
    cf[0, 0] = cf[1, 1] = cf[2, 2] = 1.0
    cf[0, 3], cf[1, 4], cf[2, 5] = -p.surge_lin_nspm, -p.sway_lin_nspm, -p.yaw_lin_nms
    cf[0, 6], cf[1, 7], cf[2, 8] = -p.surge_quad_ns2pm2, -p.sway_quad_ns2pm2, -p.yaw_quad_nms2
    cf[0, 9], cf[0, 10], cf[0, 12], cf[0, 15] = m, mxg, a22, a11
    cf[1, 11], cf[1, 13], cf[1, 16] = -m, -a11, -a22
    cf[2, 11], cf[2, 14] = -mxg, -(a22 - a11)
    m_rb, m_a = mass_matrices(p)
    return np.linalg.inv(m_rb + m_a) @ cf


_A_CACHE: dict[TugModelParams, np.ndarray] = {}


def coeffs(p: TugModelParams) -> np.ndarray:
    """:func:`_monomial_matrix` memoised on the frozen parameters (pure: same input, same output)."""
    a = _A_CACHE.get(p)
    if a is None:
        a = _A_CACHE[p] = _monomial_matrix(p)
    return a


def nu_derivative(psi: np.ndarray, nu: np.ndarray, tau: np.ndarray, current: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Body acceleration ``nu_dot`` (3, N) for yaw ``psi`` (N,), body velocity ``nu`` (3, N) and the body
    wrench ``tau`` (3, N) (props + wind), in a uniform world current ``current`` (2,) [m/s].

    ``a`` is :func:`coeffs` of the parameters. Monomial rows: ``tau (3), nu_r (3), |nu_r| nu_r (3),
    r v, r r, r u, r v_r, r u_r, u_r v_r, r v_c, r u_c``. numpy's per-call overhead, not arithmetic, is the
    cost at fleet sizes of 1-200, hence one matrix product instead of row-by-row formulas.
    """
    f = np.empty((17, nu.shape[1]))
    f[0:3] = tau
    r = nu[2]
    if current[0] or current[1]:
        c, sn = np.cos(psi), np.sin(psi)
        ucb = c * current[0] + sn * current[1]
        vcb = c * current[1] - sn * current[0]
        np.subtract(nu[0], ucb, out=f[3])
        np.subtract(nu[1], vcb, out=f[4])
        f[5] = r
        np.multiply(r, vcb, out=f[15])
        np.multiply(r, ucb, out=f[16])
    else:
        f[3:6] = nu
        f[15:17] = 0.0
    nur = f[3:6]
    np.multiply(np.abs(nur), nur, out=f[6:9])
    np.multiply(r, nu[_VRU], out=f[9:12])
    np.multiply(r, f[_VRUR], out=f[12:14])
    np.multiply(f[3], f[4], out=f[14])
    return a @ f


def tug_derivative(s: np.ndarray, tau: np.ndarray, current: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Time derivative of the stacked state ``s`` (6, N) = rows ``[x, y, psi, u, v, r]``."""
    out = np.empty_like(s)
    w = np.exp(1j * s[2]) * (s[3] + 1j * s[4])  # R(psi) [u, v] as a complex product
    out[0] = w.real
    out[1] = w.imag
    out[2] = s[5]
    out[3:] = nu_derivative(s[2], s[3:], tau, current, a)
    return out


def rk4_tugs(s: np.ndarray, tau: np.ndarray, current: np.ndarray, dt: float, p: TugModelParams) -> np.ndarray:
    """One classical RK4 step of :func:`tug_derivative` (wrench and current held over the step)."""
    k = coeffs(p)
    k1 = tug_derivative(s, tau, current, k)
    k2 = tug_derivative(s + (0.5 * dt) * k1, tau, current, k)
    k3 = tug_derivative(s + (0.5 * dt) * k2, tau, current, k)
    k4 = tug_derivative(s + dt * k3, tau, current, k)
    return s + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def semi_implicit_tugs(s: np.ndarray, tau: np.ndarray, current: np.ndarray, dt: float,
                       p: TugModelParams) -> np.ndarray:
    """One semi-implicit (symplectic) Euler step: velocities first, then positions with the new velocities.

    A quarter of RK4's cost; first order. At 100 Hz the fastest hull time constant of the default tug
    (about 0.12 s, yaw with quadratic damping at full turn) is 12 steps, and steady states are exact.
    """
    out = np.empty_like(s)
    out[3:] = s[3:] + dt * nu_derivative(s[2], s[3:], tau, current, coeffs(p))
    w = np.exp(1j * s[2]) * (out[3] + 1j * out[4])
    out[0] = s[0] + dt * w.real
    out[1] = s[1] + dt * w.imag
    out[2] = s[2] + dt * out[5]
    return out


def tug_outline(p: TugModelParams, n_points: int = 16) -> np.ndarray:
    """Hull outline in the body frame: an ellipse (length x beam) as ``n_points`` CCW vertices.

    Vertex 0 is the bow ``(length/2, 0)``, the contact point of the magnet.
    """
    ang = 2.0 * np.pi * np.arange(n_points) / n_points
    return np.column_stack((0.5 * p.length_m * np.cos(ang), 0.5 * p.beam_m * np.sin(ang)))
