"""Contact geometry and resolution: capture rules, penetration tests, impulses, incidents. Vectorised.

PURE: no clock, no randomness, no I/O. :mod:`sitl.world` decides *when* these run; this module says
what a contact is and how it is resolved.

Bodies and shapes:

* barge: the controller's convex hull polygon (``tugswarm.core.geometry.Hull``) in its body frame;
* tug vs barge: the tug's elliptical outline (``sitl.dynamics.tug_outline``, vertex 0 = the bow, where
  the magnet is). Two convex shapes overlap only if a vertex of one lies inside the other, so both
  directions are checked: outline vertices inside the hull (signed distance < 0, from ``Hull``) and hull
  vertices inside the ellipse (``(x/a)^2 + (y/b)^2 < 1`` in the tug frame). The deeper one is the contact;
  its normal ``n`` points out of the barge, towards the tug;
* tug vs tug: discs of ``tug_collision_radius_m`` around the body origins (the paper's disc robots). They
  exert no moment about a disc's own centre.

Resolution (the simulation never stops): the tug is moved out along ``n`` by the full depth (the barge
and its tugs are 20-100 times heavier, and moving it could push it into other tugs; two free tugs share
the correction equally), then if the contact point is approaching, a normal impulse
``j = -(1 + e) v_n / (w_a + w_b)`` is exchanged, ``w = J M^-1 J^T`` being each body's inverse effective
mass along ``n`` at the contact point (``J = [n_x, n_y, r x n]`` in its body frame), so momentum is
conserved and tugs never pass through the barge or each other.

Capture (magnetic, the paper's Fig. 1): a free, *armed* tug whose bow is within ``capture_tolerance_m``
of the hull (or inside it) with ``|v_n| <= capture_speed_mps`` at the bow attaches there. A fast impact
disarms the magnet (the tug bounced); it re-arms after ``rearm_time_s`` or once the bow is more than
``rearm_distance_m`` clear. :meth:`World.release` disarms until the bow is ``rearm_distance_m`` clear.

Incidents (``Incident(t, kind, who, severity)``):

* ``"barge_impact"``, who ``(i,)``: a tug's hull outline hit the barge hull with normal speed above the
  capture limit (a tug hitting an *attached* tug is a ``"tug_collision"``); severity = normal approach speed [m/s];
* ``"tug_collision"``, who ``(i, j)`` with ``i < j``: tug discs overlap, recorded once per contact episode
  (an episode ends when they are ``contact_slop_m`` apart); severity = overlap depth at onset [m];
* ``"workspace_exit"``, who ``(i,)``: a tug's origin left the workspace disc centred on the barge's centre
  of mass (the paper's workspace); once per exit; severity = distance beyond the radius [m]. There is no
  wall: the pond is larger than the controller's workspace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = [
    "ContactParams",
    "Incident",
    "BargeContacts",
    "barge_contacts",
    "disc_pairs",
    "PairList",
    "inverse_effective_mass",
    "point_velocity",
    "normal_speed",
    "pair_response",
    "barge_response",
]


@dataclass(frozen=True, slots=True)
class ContactParams:
    """Capture, collision and workspace rules. Raises ValueError naming the field when out of range."""

    capture_speed_mps: float = 0.15
    """Largest normal speed of the bow against the hull at which the magnet captures."""
    capture_tolerance_m: float = 0.01
    """Bow-to-hull distance within which the magnet reaches."""
    tug_collision_radius_m: float = 0.25
    """Disc radius of a tug for tug-tug contact (a 0.5 m tug's half length: the bounding disc)."""
    workspace_radius_m: float = 8.0
    restitution: float = 0.3
    rearm_distance_m: float = 0.05
    rearm_time_s: float = 1.0
    contact_slop_m: float = 0.005
    """Separation beyond touching that ends a tug-tug contact episode (so one collision is one incident)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{f.name}: must be finite and >= 0, got {value}")
        for name in ("capture_tolerance_m", "tug_collision_radius_m", "workspace_radius_m"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")
        if self.restitution > 1.0:
            raise ValueError(f"restitution: must be in 0..1, got {self.restitution}")


@dataclass(frozen=True, slots=True)
class Incident:
    """Something the controller should not have let happen; the simulation resolved it and went on."""

    t: float
    """Sim time [s]."""
    kind: str
    """``"barge_impact"``, ``"tug_collision"`` or ``"workspace_exit"``."""
    who: tuple[int, ...]
    """Tug indices involved (sorted for a collision)."""
    severity: float
    """Normal speed [m/s] for an impact; overlap depth [m] for a collision; distance outside [m] for an exit."""


@dataclass(frozen=True, slots=True, eq=False)
class BargeContacts:
    """Deepest contact of each queried tug with the barge hull (world frame, arrays over those tugs)."""

    depth: np.ndarray
    """(k,) penetration depth, > 0 when overlapping [m]."""
    point: np.ndarray
    """(k, 2) contact point [m]."""
    normal: np.ndarray
    """(k, 2) unit normal out of the barge, towards the tug."""
    bow_distance: np.ndarray
    """(k,) signed distance of the bow from the hull (negative inside) [m]."""
    bow_point: np.ndarray
    """(k, 2) the bow [m]."""
    bow_normal: np.ndarray
    """(k, 2) hull outward normal at the bow's closest boundary point."""

    def subset(self, mask: np.ndarray) -> BargeContacts:
        """The contacts selected by a boolean mask or index array."""
        return BargeContacts(self.depth[mask], self.point[mask], self.normal[mask], self.bow_distance[mask],
                             self.bow_point[mask], self.bow_normal[mask])


def barge_contacts(
    tug_xy: np.ndarray, tug_yaw: np.ndarray, outline: np.ndarray, semi_axes: tuple[float, float],
    hull, barge_xy: np.ndarray, barge_yaw: float, near_m: float = 0.0,
) -> BargeContacts:
    """Deepest tug-outline / hull overlap for ``k`` tugs (arrays of length k) and their bows.

    Penetration of outline vertices uses the convex polygon's half-planes (``max_k (p - a_k) . n_k`` is the
    exact signed distance of an inside point). The bow's distance is exact (``Hull.closest_boundary_points``)
    wherever it is within ``near_m`` of the hull; farther out it is the half-plane lower bound, which is
    enough to say "not within ``near_m``".

    Args:
        tug_xy: (k, 2) tug body origins (world).
        tug_yaw: (k,) tug yaws.
        outline: (P, 2) tug outline in its body frame, vertex 0 = bow.
        semi_axes: ``(a, b)`` of the tug ellipse (half length, half beam).
        hull: the barge ``Hull`` (body frame).
        barge_xy, barge_yaw: barge pose (world).
        near_m: bow distance below which the exact distance and normal are computed.
    """
    k = len(tug_xy)
    rows = np.arange(k)
    cb, sb = math.cos(barge_yaw), math.sin(barge_yaw)
    rot = np.array([[cb, -sb], [sb, cb]])  # world -> barge: p_b = p_w @ rot; back: p_b @ rot.T
    centre = (tug_xy - barge_xy) @ rot
    rel = tug_yaw - barge_yaw
    cr, sr = np.cos(rel)[:, None], np.sin(rel)[:, None]
    ox = cr * outline[:, 0] - sr * outline[:, 1] + centre[:, 0:1]  # (k, P) outline in the barge frame
    oy = sr * outline[:, 0] + cr * outline[:, 1] + centre[:, 1:2]
    nrm = hull.normals
    off = (hull.vertices * nrm).sum(axis=1)
    plane = ox[..., None] * nrm[:, 0] + oy[..., None] * nrm[:, 1] - off  # (k, P, K)
    sd = plane.max(axis=2)  # exact inside, a lower bound outside
    worst = sd.argmin(axis=1)
    depth = -sd[rows, worst]
    point_b = np.stack((ox[rows, worst], oy[rows, worst]), axis=1)
    normal_b = nrm[plane[rows, worst].argmax(axis=1)]
    # hull vertices inside the tug ellipse (a hull corner poking into a tug's side)
    a, b = semi_axes
    v = hull.vertices
    vx, vy = v[:, 0] - centre[:, 0:1], v[:, 1] - centre[:, 1:2]
    qx, qy = cr * vx + sr * vy, cr * vy - sr * vx  # (k, K) in the tug frame
    s2 = (qx / a) ** 2 + (qy / b) ** 2
    if (s2 < 1.0).any():
        sq = np.sqrt(np.maximum(s2, 1e-18))
        vdepth = np.where(s2 < 1.0, np.sqrt(qx * qx + qy * qy) * (1.0 / sq - 1.0), -np.inf)
        vbest = vdepth.argmax(axis=1)
        vd = vdepth[rows, vbest]
        use_v = vd > depth
        ex, ey = qx[rows, vbest] / (a * a), qy[rows, vbest] / (b * b)  # ellipse normal towards the vertex
        en = np.hypot(ex, ey)
        nx_t, ny_t = -ex / en, -ey / en  # push the tug away from the vertex: out of the barge
        nv = np.stack((cr[:, 0] * nx_t - sr[:, 0] * ny_t, sr[:, 0] * nx_t + cr[:, 0] * ny_t), axis=1)
        depth = np.where(use_v, vd, depth)
        point_b = np.where(use_v[:, None], v[vbest], point_b)
        normal_b = np.where(use_v[:, None], nv, normal_b)
    bow_b = np.stack((ox[:, 0], oy[:, 0]), axis=1)
    bow_sd = sd[:, 0].copy()
    bow_n = nrm[plane[:, 0].argmax(axis=1)]
    close = bow_sd <= near_m
    if close.any():
        proj = hull.closest_boundary_points(bow_b[close])
        bow_sd[close] = proj.signed_distance
        bow_n[close] = proj.normal
    return BargeContacts(
        depth=depth, point=point_b @ rot.T + barge_xy, normal=normal_b @ rot.T,
        bow_distance=bow_sd, bow_point=bow_b @ rot.T + barge_xy, bow_normal=bow_n @ rot.T,
    )


def disc_pairs(xy: np.ndarray, reach_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs ``(i, j)`` (i < j) of points closer than ``reach_m``, with their distances.

    Brute force for small fleets (one (N, N) pass is cheaper than building a tree below ~100 tugs);
    a scipy cKDTree beyond.
    """
    n = len(xy)
    if n < 2:
        e = np.zeros(0, dtype=np.intp)
        return e, e, np.zeros(0)
    if n <= 96:
        dx = xy[:, 0][:, None] - xy[:, 0][None, :]
        dy = xy[:, 1][:, None] - xy[:, 1][None, :]
        d2 = dx * dx + dy * dy
        i, j = np.nonzero(np.triu(d2 < reach_m * reach_m, 1))
        return i, j, np.sqrt(d2[i, j])
    from scipy.spatial import cKDTree  # imported lazily: only large fleets pay for it

    pairs = cKDTree(xy).query_pairs(reach_m, output_type="ndarray")
    if len(pairs) == 0:
        e = np.zeros(0, dtype=np.intp)
        return e, e, np.zeros(0)
    i, j = pairs[:, 0], pairs[:, 1]
    diff = xy[j] - xy[i]
    return i, j, np.hypot(diff[:, 0], diff[:, 1])


class PairList:
    """Verlet list of tug pairs: all pairs within ``reach + margin`` are cached and re-listed only once the
    fastest tug could have covered half the margin, so most steps test a handful of pairs, not N^2/2.

    Args:
        reach_m: the distance queried each step.
        margin_m: the list's skin (0.3 m: re-listed about every 0.1 s at a tug's full speed).
    """

    __slots__ = ("reach", "margin", "_i", "_j", "_travel", "last_speed")

    def __init__(self, reach_m: float, margin_m: float = 0.3) -> None:
        self.reach, self.margin = reach_m, margin_m
        self._i = self._j = None
        self._travel = math.inf
        self.last_speed = math.inf
        """The fastest tug's speed at the last :meth:`pairs` call [m/s] (the world reuses it)."""

    def pairs(self, s: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pairs ``(i, j)``, i < j, closer than ``reach_m``, with distances, for the state ``s`` (6, N) after a
        step of ``dt`` (its velocity rows bound how far anyone moved)."""
        if s.shape[1]:
            self.last_speed = math.sqrt(float((s[3] * s[3] + s[4] * s[4]).max()))
            self._travel += dt * self.last_speed
        if 2.0 * self._travel >= self.margin:
            self._i, self._j, _ = disc_pairs(s[:2].T, self.reach + self.margin)
            self._travel = 0.0
        vi, vj = self._i, self._j
        if not len(vi):
            return vi, vj, np.zeros(0)
        d = np.hypot(s[0, vj] - s[0, vi], s[1, vj] - s[1, vi])
        close = d < self.reach
        return vi[close], vj[close], d[close]


def point_velocity(v_xy: np.ndarray, yaw_rate: np.ndarray | float, lever: np.ndarray) -> np.ndarray:
    """World velocity (k, 2) of points at world lever arms ``lever`` (k, 2) from bodies moving at
    origin velocity ``v_xy`` (k, 2) or (2,) and yaw rate ``yaw_rate`` (k,) or scalar."""
    out = np.empty(lever.shape)
    out[:, 0] = -lever[:, 1]
    out[:, 1] = lever[:, 0]
    out *= np.asarray(yaw_rate)[..., None] if np.ndim(yaw_rate) else yaw_rate
    out += v_xy
    return out


def normal_speed(point: np.ndarray, normal: np.ndarray, xy: np.ndarray, v_world: np.ndarray, yaw_rate: np.ndarray,
                 barge_xy: np.ndarray, barge_v: np.ndarray, barge_r: float) -> np.ndarray:
    """(k,) speed of tug points ``point`` (k, 2) relative to the barge's surface there, along ``normal``
    (out of the barge): negative when approaching."""
    vt = point_velocity(v_world, yaw_rate, point - xy)
    vb = point_velocity(barge_v, barge_r, point - barge_xy)
    return ((vt - vb) * normal).sum(axis=1)


def inverse_effective_mass(
    m_inv: np.ndarray, yaw: np.ndarray | float, lever: np.ndarray | None, normal: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``w = J M^-1 J^T`` and the body-frame velocity change per unit impulse ``M^-1 J^T`` (k, 3).

    Args:
        m_inv: (3, 3) inverse inertia of the body in its body frame (symmetric).
        yaw: body yaw(s).
        lever: (k, 2) world vector from the body origin to the contact point; None for a contact on the
            line through the origin (a disc): no moment about it.
        normal: (k, 2) world unit normal along which the impulse acts on this body.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    jac = np.empty((len(normal), 3))
    jac[:, 0] = c * normal[:, 0] + s * normal[:, 1]
    jac[:, 1] = c * normal[:, 1] - s * normal[:, 0]
    if lever is None:
        dnu = jac[:, :2] @ m_inv[:2]
        return (jac[:, :2] * dnu[:, :2]).sum(axis=1), dnu
    jac[:, 2] = lever[:, 0] * normal[:, 1] - lever[:, 1] * normal[:, 0]  # z of r x n (frame-invariant)
    dnu = jac @ m_inv
    return (jac * dnu).sum(axis=1), dnu


def _restitution(approach: np.ndarray, p: ContactParams) -> np.ndarray:
    # bounce only real impacts; slower contacts are inelastic, so a tug pressing on a hull rests there
    return np.where(approach > p.capture_speed_mps, p.restitution, 0.0)


def pair_response(
    xy: np.ndarray, v_world: np.ndarray, yaw: np.ndarray, attached: np.ndarray, i: np.ndarray, j: np.ndarray,
    dist: np.ndarray, p: ContactParams, tug_minv: np.ndarray, comp_minv: np.ndarray,
    barge_xy: np.ndarray, barge_yaw: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position corrections and impulses for overlapping tug discs (pairs ``i < j``, ``dist < 2 rho``).

    Pairs of two attached tugs must be filtered out by the caller. An attached end belongs to the barge
    composite: it does not move, and its share of the impulse goes to the barge.

    Returns:
        ``(dxy (N, 2), dnu (N, 3), dnu_barge (3,))``: world position corrections and body-velocity
        changes of the free tugs, and the barge composite's body-velocity change.
    """
    n = len(xy)
    dxy, dnu, dnu_b = np.zeros((n, 2)), np.zeros((n, 3)), np.zeros(3)
    rho = p.tug_collision_radius_m
    diff = xy[j] - xy[i]
    ok = dist > 1e-12
    nrm = diff / np.where(ok, dist, 1.0)[:, None]
    nrm[~ok] = (1.0, 0.0)  # coincident centres: separate along x
    ai, aj = attached[i], attached[j]
    share_i = np.where(ai, 0.0, np.where(aj, 1.0, 0.5))
    corr = (2.0 * rho - dist)[:, None] * nrm
    np.add.at(dxy, i, -share_i[:, None] * corr)
    np.add.at(dxy, j, (1.0 - share_i)[:, None] * corr)
    vn = ((v_world[j] - v_world[i]) * nrm).sum(axis=1)
    hit = vn < 0.0
    if not hit.any():
        return dxy, dnu, dnu_b
    i, j, nrm, vn, ai, aj = i[hit], j[hit], nrm[hit], vn[hit], ai[hit], aj[hit]
    # impulse on j along +n, on i along -n (discs: no moment about their own centres)
    w_i, d_i = inverse_effective_mass(tug_minv, yaw[i], None, -nrm)
    w_j, d_j = inverse_effective_mass(tug_minv, yaw[j], None, nrm)
    any_att = ai.any() or aj.any()
    if any_att:  # an attached end acts through the barge composite at the contact point
        lever = xy[i] + rho * nrm - barge_xy
        wi_b, di_b = inverse_effective_mass(comp_minv, barge_yaw, lever, -nrm)
        wj_b, dj_b = inverse_effective_mass(comp_minv, barge_yaw, lever, nrm)
        w_i, w_j = np.where(ai, wi_b, w_i), np.where(aj, wj_b, w_j)
    imp = -(1.0 + _restitution(-vn, p)) * vn / (w_i + w_j)
    np.add.at(dnu, i[~ai], d_i[~ai] * imp[~ai, None])
    np.add.at(dnu, j[~aj], d_j[~aj] * imp[~aj, None])
    if any_att:
        dnu_b += (di_b[ai] * imp[ai, None]).sum(axis=0) + (dj_b[aj] * imp[aj, None]).sum(axis=0)
    return dxy, dnu, dnu_b


def barge_response(
    c: BargeContacts, xy: np.ndarray, v_world: np.ndarray, yaw: np.ndarray, yaw_rate: np.ndarray,
    p: ContactParams, tug_minv: np.ndarray, comp_minv: np.ndarray,
    barge_xy: np.ndarray, barge_v: np.ndarray, barge_yaw: float, barge_r: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Resolve ``k`` tug-barge contacts (all with ``c.depth > 0``): push out, then a normal impulse.

    Returns:
        ``(dxy (k, 2), dnu (k, 3), dnu_barge (3,), approach_speed (k,))``; the approach speed is the
        normal speed of the contact point towards the hull before the impulse (<= 0 when separating).
    """
    dxy = c.depth[:, None] * c.normal
    lever_t, lever_b = c.point - xy, c.point - barge_xy
    vn = normal_speed(c.point, c.normal, xy, v_world, yaw_rate, barge_xy, barge_v, barge_r)
    hit = vn < 0.0
    dnu, dnu_b = np.zeros((len(xy), 3)), np.zeros(3)
    if hit.any():
        w_t, d_t = inverse_effective_mass(tug_minv, yaw[hit], lever_t[hit], c.normal[hit])
        w_b, d_b = inverse_effective_mass(comp_minv, barge_yaw, lever_b[hit], -c.normal[hit])
        imp = -(1.0 + _restitution(-vn[hit], p)) * vn[hit] / (w_t + w_b)
        dnu[hit] = d_t * imp[:, None]
        dnu_b = (d_b * imp[:, None]).sum(axis=0)
    return dxy, dnu, dnu_b, -vn
