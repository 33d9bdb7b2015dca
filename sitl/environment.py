"""Environment: a uniform water current (optionally slowly varying) and wind, plus the wind-force model.

PURE: randomness comes from a ``numpy.random.Generator`` the caller passes in; no clock, no I/O.

Conventions: both directions give the way the flow GOES (towards), in the world ENU yaw convention
(CCW from east, radians). This is the oceanographic "set" for the current, and it is NOT the
meteorological "wind from" direction: a wind blowing towards the east has ``wind_direction_rad = 0``.

Current (Fossen/MSS style, reference notes A4): irrotational, horizontal, uniform over the pond; the
hull sees it through ``nu_r = nu - nu_c``. Optional variation: speed and direction each follow a
first-order Gauss-Markov (Ornstein-Uhlenbeck) process about their means, ``x_dot = -x / tau + w``,
discretised exactly (``x <- x e^(-dt/tau) + sigma sqrt(1 - e^(-2 dt/tau)) n``, stationary std ``sigma``)
and bounded (speed clipped to ``[0, current_speed_max_mps]``, direction deviation to +-3 sigma), the
bounded first-order form MSS-style simulators use. Wind gusts use the same process on the wind speed.

Wind force (MSS form, reference A4, with the small-craft coefficients ``C_X = -cx cos g``,
``C_Y = -cy sin g``, ``C_N = cn sin 2g``; ``g`` is the angle the *relative* wind comes from,
counter-clockwise from the bow in our y-to-port body frame):
``tau_w = 0.5 rho_air V_rw^2 [C_X A_F, C_Y A_L, C_N A_L L]``. With ``w`` the air velocity relative to
the hull in the body frame and ``V = |w|``: ``cos g = -w_x / V``, ``sin g = -w_y / V``, so the force is
``X = 0.5 rho cx A_F V w_x``, ``Y = 0.5 rho cy A_L V w_y``, ``N = rho cn A_L L w_x w_y`` (no trig): drag
along the relative wind, and for ``cn > 0`` a moment that turns the bow into the wind (weathervaning).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["EnvironmentParams", "Environment", "wind_wrench", "vessel_wind", "RHO_AIR"]

RHO_AIR = 1.224  # kg/m^3, MSS wind examples


@dataclass(frozen=True, slots=True)
class EnvironmentParams:
    """Current and wind over the whole pond (uniform). Defaults: calm water, no wind.

    Raises:
        ValueError: naming the field when a value is out of range.
    """

    current_speed_mps: float = 0.0
    current_direction_rad: float = 0.0
    """Direction the water flows towards (ENU, CCW from east)."""
    current_tau_s: float = 0.0
    """Gauss-Markov time constant of the current variation; 0 = constant current."""
    current_speed_sigma_mps: float = 0.0
    current_direction_sigma_rad: float = 0.0
    current_speed_max_mps: float = 2.0
    """Upper bound of the varying current speed."""
    wind_speed_mps: float = 0.0
    wind_direction_rad: float = 0.0
    """Direction the wind blows towards (ENU, CCW from east) - not the meteorological 'from'."""
    wind_tau_s: float = 0.0
    """Gauss-Markov time constant of gusts (speed only); 0 = steady wind."""
    wind_speed_sigma_mps: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise ValueError(f"{f.name}: must be finite, got {value}")
            if not f.name.endswith("direction_rad") and value < 0.0:
                raise ValueError(f"{f.name}: must be >= 0, got {value}")
        if self.current_speed_mps > self.current_speed_max_mps:
            raise ValueError(
                f"current_speed_mps: must be <= current_speed_max_mps ({self.current_speed_max_mps}), "
                f"got {self.current_speed_mps}"
            )
        if self.current_speed_mps > 5.0:
            raise ValueError(f"current_speed_mps: must be <= 5 m/s for a model pond, got {self.current_speed_mps}")
        if self.wind_speed_mps > 40.0:
            raise ValueError(f"wind_speed_mps: must be <= 40 m/s, got {self.wind_speed_mps}")


def _ou(x: float, dt: float, tau: float, sigma: float, rng: np.random.Generator) -> float:
    a = math.exp(-dt / tau)
    return x * a + sigma * math.sqrt(1.0 - a * a) * float(rng.standard_normal())


class Environment:
    """Time-varying current and wind of one world (mutable state, advanced by :meth:`step`).

    Args:
        params: the environment parameters.
        rng: the generator for the Gauss-Markov variation (drawn only when a variation is enabled, so a
            calm run consumes no random numbers).
    """

    __slots__ = ("params", "_rng", "_dv", "_dpsi", "_dw", "current_mps", "wind_mps")

    def __init__(self, params: EnvironmentParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng
        self._dv = self._dpsi = self._dw = 0.0
        self.current_mps = np.zeros(2)
        """(2,) current velocity in the world frame now [m/s]."""
        self.wind_mps = np.zeros(2)
        """(2,) wind (air) velocity in the world frame now [m/s]."""
        self._update_vectors()

    def _update_vectors(self) -> None:
        p = self.params
        speed = min(max(p.current_speed_mps + self._dv, 0.0), p.current_speed_max_mps)
        psi = p.current_direction_rad + self._dpsi
        self.current_mps = np.array([speed * math.cos(psi), speed * math.sin(psi)])
        w = max(p.wind_speed_mps + self._dw, 0.0)
        self.wind_mps = np.array([w * math.cos(p.wind_direction_rad), w * math.sin(p.wind_direction_rad)])

    def step(self, dt: float) -> None:
        """Advance the variation processes by ``dt`` seconds (no-op for a constant environment)."""
        p = self.params
        changed = False
        if p.current_tau_s > 0.0 and (p.current_speed_sigma_mps > 0.0 or p.current_direction_sigma_rad > 0.0):
            self._dv = _ou(self._dv, dt, p.current_tau_s, p.current_speed_sigma_mps, self._rng)
            bound = 3.0 * p.current_direction_sigma_rad
            self._dpsi = min(max(_ou(self._dpsi, dt, p.current_tau_s, p.current_direction_sigma_rad, self._rng),
                                 -bound), bound)
            changed = True
        if p.wind_tau_s > 0.0 and p.wind_speed_sigma_mps > 0.0:
            self._dw = _ou(self._dw, dt, p.wind_tau_s, p.wind_speed_sigma_mps, self._rng)
            changed = True
        if changed:
            self._update_vectors()


def wind_wrench(
    wind_mps: np.ndarray,
    psi: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    area_frontal_m2: float,
    area_lateral_m2: float,
    length_m: float,
    cx: float,
    cy: float,
    cn: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body-frame wind force and moment ``(X, Y, N)`` on hulls with yaw ``psi`` and body velocity (u, v).

    Vectorised: ``psi``, ``u``, ``v`` may be arrays of equal shape (one entry per hull) or floats.
    """
    c, s = np.cos(psi), np.sin(psi)
    wx = c * wind_mps[0] + s * wind_mps[1] - u  # air relative to the hull, body frame
    wy = c * wind_mps[1] - s * wind_mps[0] - v
    speed = np.sqrt(wx * wx + wy * wy)
    q = 0.5 * RHO_AIR
    return (q * cx * area_frontal_m2 * speed * wx,
            q * cy * area_lateral_m2 * speed * wy,
            2.0 * q * cn * area_lateral_m2 * length_m * wx * wy)


def vessel_wind(wind_mps: np.ndarray, psi, u, v, vessel) -> np.ndarray:
    """:func:`wind_wrench` as one array (3,) or (3, N), with the areas and coefficients of ``vessel``
    (anything with ``windage_frontal_m2, windage_lateral_m2, length_m, wind_cx, wind_cy, wind_cn``:
    ``TugModelParams`` and ``BargeParams`` both do)."""
    return np.array(wind_wrench(wind_mps, psi, u, v, vessel.windage_frontal_m2, vessel.windage_lateral_m2,
                                vessel.length_m, vessel.wind_cx, vessel.wind_cy, vessel.wind_cn))
