"""From estimates to what a Rover boat can do: the field velocity, then a heading and a forward speed.

The pipeline, for the own tug at world position ``p_i`` with the barge at ``p_b``, yaw ``psi_b``:

1. Barge frame: ``r_i = R(-psi_b) (p_i - p_b)``, and likewise every neighbour the sensing model
   admits (neighbours.py: within the field's range of our estimate).
2. The configured law (laws.py) gives the body-frame velocity ``u_i``; for the paper's law that is
   ``u_i = -k grad_i phi_i`` (eq. 11). The field is evaluated once, with the scalar
   `field.potential`, and the law's one-robot form (`laws.velocity_of_one`) reuses it; a law
   without one is evaluated as a batch with the own tug as row 0 (milliseconds for nine rows,
   where the one-robot paper law takes tens of microseconds; a test checks the two forms agree).
3. World frame: ``v = R(psi_b) u_i`` plus, when ``barge_feedforward``, the velocity of the barge's
   material point under the tug, ``v_b + r_b x (p_i - p_b)``. The paper's object is fixed; a
   drifting or towed barge is not, and without the feed-forward the field would chase it with a
   lag proportional to its speed (the field is a position law in the barge frame, so ``dr/dt = u``
   holds only if the tug also moves with the frame).
4. Docking and speed limits. The law's velocity is first scaled down to ``vmax`` (direction kept:
   the cap below cuts only the normal component, and on a law velocity of tens of m/s, such as the
   capture law's gain x distance far off the hull, it left the part along the hull whole and turned
   the tugs sideways). The approach speed towards the hull (the body-frame velocity's
   component against the outward normal) is capped at ``sqrt(2 a e) + v_dock``, ``e`` the hull
   clearance: a boat is not an integrator, it needs room to stop (ArduPilot's speed loop is slewed
   by ATC_DECEL_MAX, the hull has momentum), and a law that commands full speed until contact makes
   it hit the barge (seen in the SITL: 0.3 m/s impacts) instead of docking at ``v_dock``, below the
   magnet's capture speed. Only the normal component is cut; sliding along the hull is untouched.
   The paper's law is far below the cap (its speed is proportional to ``e``). Then ``|v| <= vmax``
   (scaled, direction kept).
5. What the boat can do. ArduPilot Rover does not track a 2-D velocity: it turns a velocity target
   into a *heading* and a *forward speed* (reference §2.3), and a boat moves along its heading.
   So the field velocity ``v`` becomes:

   - heading ``psi_cmd``: the direction of ``v`` (direction of travel) when ``|v| >=
     heading_hold_speed``; below that, the tug's *current* heading (a near-zero vector has no
     meaningful direction, and Rover steers a zero vector to north);
   - forward speed ``s = max(0, v . h)``, with ``h`` the unit vector of the tug's *current*
     heading: the part of the field velocity the boat can deliver right now. It is ``|v|`` when
     the tug points where the field wants, falls off as ``cos`` of the heading error, and is 0
     beyond 90 deg: a tug facing away turns first (on its skid-steer thrusters, at Rover's own
     turn-rate and lateral-acceleration limits, ATC_STR_RAT_MAX / ATC_TURN_MAX_G) instead of
     driving off along the wrong line or reversing. Since the field velocity is bounded by
     ``vmax`` and ``s <= |v|``, the tug never moves faster than the field asks. It may move
     *elsewhere*: along a heading off ``v`` its closing speed on a neighbour is ``s h . e``, up to
     ``s`` where the field's own is ``v . e`` (8 limits it).

   The commanded velocity is ``s`` along ``psi_cmd``.
6. Near the hull the boat, not the field, sets the last limits. Step 4 caps the *field's* normal
   component, but the boat moves along its current heading and its bow swings when it turns; with
   Rover's default speed loop (ATC_SPEED_P/I 0.2) a 0.5 m boat also slows down much later than it
   is told to. The SITL measured bow approach speeds of 0.15-0.18 m/s at contact against a planned
   0.05-0.10 (the magnet's limit is 0.15: barge impacts, one of them in CI). So:

   - the forward speed is cut until the closing speed *along the heading*, relative to the barge's
     material point, plus the bow's swing towards the hull (yaw rate x ``robot_radius``), plus the
     measured overshoot of the tug's own closing speed over the cap, fits the cap
     (`delivered_approach_limit`); the plan's deceleration is 0.025 m/s^2, half what the boat can
     do, because the speed loop lags it by about a second;
   - within ``hull_turn_clearance_m`` the commanded heading of a *moving* tug is at most a step from
     the current one, shrinking linearly to ``hull_heading_step_rad`` at contact
     (`limit_turn_near_hull`): a tug that arrives turning straightens out before its bow reaches
     the hull. A tug told to stop and turn in place turns freely: its outline lies inside its disc,
     so a turn cannot touch the barge while the disc is clear (in a live run the limit made a tug
     beside a corner turn at 0.07 rad/s).

   In 12 in-memory SITL runs of three tugs (tests/helpers.SitlPair, starts jittered by 0.3 m and
   20 deg, 0.1 s neighbour latency) they brought the worst bow approach speed at the hull from
   0.160/0.179 m/s (vmax 0.2/0.3) to 0.112/0.103, and the time for all three to attach from a
   median of 28/17 s (max 47/53) to 20/18 s (max 21/19).

7. At the hull the boat, not the law, finishes the docking. A law that has (almost) nothing left to
   do at contact (it moves the tug along the hull, and away from it, slower than
   ``heading_hold_speed``; `contact_push`), with the disc's clearance within
   ``contact_push_clearance_m``, leaves a boat wherever its *disc* touched: the magnet is on the bow,
   and a boat lying side-on beside a vertex, or a few degrees off the normal, touches with its disc
   but not its bow (the capture law's nominal there is ``-e n``: outwards once the disc overlaps, so
   the boat drifted off and circled back, 41-62 s instead of 20 s in 7 of 20 live demo runs). So
   there the tug turns its bow to the hull (towards its closest point, ``-n``: at a vertex, the
   vertex itself), in place while its heading is more than ``contact_push_heading_tolerance_rad``
   off, then creeps in at ``dock_speed`` (below the magnet's capture speed; the docking cap of 6
   still applies) until the attachment sensor, or the capture tolerance, ends the approach (not beside
   a barge whose point under the tug moves: the push has no feed-forward). The tug docks where its
   disc touched: that is the law's landing point when the law brought it there, but the push reads
   the law's velocity, not its plan, so a tug the law leaves still at the hull for another reason
   (held by the safety filter between two neighbours) is docked there too. It turns rather than
   travels: the bow is ``robot_radius`` ahead of the centre, so pointing it at the closest hull point
   puts it within the band of the hull, and the centre moves at most the band (3 cm) before the magnet
   catches, along the hull's normal. Beside neighbours on the same edge that motion keeps the spacing;
   at a vertex it can close on a neighbour round the corner by up to 3 cm, below what the law itself
   would keep (the law is not asked).
8. Beside a neighbour the boat, not the field, keeps the spacing. The laws keep their spacing for
   robots that move as told; a boat moves along its heading, at ``v . h``, so its closing speed on a
   neighbour the field steers past can be ``s`` where the field's is ``v . e`` or less (5), and the
   speed loop and the hull's momentum carry it on after it is told to stop. In
   ``configs/fig8-boats.toml`` with the capture law two tugs came to 0.000 m of disc clearance (against
   a floor of 0.05 m): one crept past the other along its heading while it turned away, its turn held
   to small steps at the hull (6). So the forward speed is cut until every neighbour whose disc the
   heading's line, the commanded heading's, or the turn between them crosses within ``2 rho + g``,
   ``g = dmin - spacing_tolerance / 2`` (``controller.spacing_tolerance_m``: half the tolerance above
   the floor, the other half for the estimates' errors), is closed on no faster than the boat can still
   stop at ``g``: ``sqrt(2 a w (gap - g))`` at the docking deceleration, ``w`` 1/2 beside a free
   neighbour (it limits itself the same way) and 1 beside an attached one, less the measured overshoot
   (`delivered_spacing_limit`). A tug passing a neighbour with that to spare is not slowed; a tug closer
   than ``g`` moves only along headings that open the gap (or close it by 1 cm at most: docking beside a
   neighbour), and turns in place until it has one (a turn in place keeps the outline inside the disc).
   The field is not changed: the laws' guarantees are for their robots. What it cannot keep is what the
   tug does not see: the SITL's GPS errors (2 cm white, a bias walking 2 mm/sqrt(s)) put true gaps up
   to 6 cm from the estimated ones (configs/fig6-boats.toml: a tug docked 0.195 m from its neighbour,
   against a floor of 0.20, where both cores saw 0.26).

How it is put on the wire (``VelocitySetpoint``): Rover's velocity + yaw target (type_mask 2535)
*reverses* (speed negated) whenever the north component ``vx`` is negative, whatever the frame
(GCS_MAVLink_Rover.cpp: "we are using the x-axis velocity to determine direction"; the SITL emulates
it). A velocity pointing south with an explicit yaw therefore makes a boat point south and back up
north. A velocity-only target (3559) steers to ``atan2(vy, vx)`` at ``+|v|``: exactly our heading,
forward. So by default a moving setpoint carries no yaw (its direction *is* the heading), and only a
zero-speed setpoint carries the explicit yaw ``psi_cmd`` (speed 0 cannot reverse). Either way the
heading is never north by accident. ``always_send_yaw`` sends the yaw on every setpoint, for a codec
that encodes Rover's quirk itself.

Pure: numpy and math only. Textbook letters are allowed in this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tugswarm.core.estimator import BargeEstimate, OwnEstimate
from tugswarm.core.field import potential
from tugswarm.core.field_params import FieldParams
from tugswarm.core.frames import rotate
from tugswarm.core.geometry import BoundaryPoint, Hull
from tugswarm.core.laws import ControlLaw, steer_of_one

__all__ = [
    "ControlParams",
    "ControlOutput",
    "body_frame",
    "law_velocity",
    "docking_limit",
    "approach_cap_mps",
    "delivered_approach_limit",
    "delivered_spacing_limit",
    "limit_turn_near_hull",
    "field_velocity",
    "contact_push",
    "boat_command",
    "compute",
]

_ZERO_SPEED_MPS = 1e-4
"""Below this the speed is sent as zero: float32 on the wire gives a vector that small no reliable direction."""
_GRAZE_M = 0.01
"""A straight line that brings a tug at most this much closer to a neighbour is not limited (`delivered_spacing_limit`)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class ControlParams:
    """How the field velocity is limited and turned into a boat command."""

    vmax_mps: float = 0.3
    """Speed limit of the commanded velocity [m/s]."""
    heading_hold_speed_mps: float = 0.03
    """Below this field speed the tug keeps its current heading [m/s]."""
    barge_feedforward: bool = True
    """Add the barge's velocity under the tug (module doc, step 3)."""
    always_send_yaw: bool = False
    """Put the explicit yaw on every setpoint (module doc: only safe if the codec handles Rover's vx < 0 reversal)."""
    approach_decel_mps2: float | None = 0.025
    """Deceleration the approach speed towards the hull is planned with (module doc, 4); None = no cap."""
    dock_speed_mps: float = 0.05
    """Approach speed allowed at contact (below the magnet's capture speed) [m/s]."""
    hull_heading_step_rad: float | None = 0.05
    """Largest heading change commanded at contact (module doc, 6); None = no limit [rad]."""
    hull_turn_clearance_m: float = 0.3
    """Clearance beyond which headings are not limited; the step grows linearly to pi there [m]."""
    contact_push_clearance_m: float | None = 0.03
    """Disc clearance within which a tug the law leaves (almost) still turns its bow to the hull and creeps in
    (module doc, 7) [m]; None = off."""
    contact_push_heading_tolerance_rad: float = 0.1
    """The contact push turns in place until its heading is within this of the way into the hull [rad]."""
    contact_push_undo_rate_per_s: float = 5.0
    """Once the disc overlaps the hull, an outward law velocity up to this x the overlap is the law undoing the
    overlap, not leaving (the capture law's gain is 3/s) [1/s]."""
    spacing_tolerance_m: float | None = 0.05
    """How far below ``dmin`` a pair may come (``controller.spacing_tolerance_m``: the study's floor is ``dmin``
    minus this); the boat's own motion keeps half of it in hand (module doc, 8) [m]. None = no limit."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.vmax_mps) and self.vmax_mps > 0):
            raise ValueError(f"vmax_mps: must be > 0, got {self.vmax_mps!r}")
        if not (math.isfinite(self.heading_hold_speed_mps) and self.heading_hold_speed_mps >= 0):
            raise ValueError(f"heading_hold_speed_mps: must be >= 0, got {self.heading_hold_speed_mps!r}")
        if self.approach_decel_mps2 is not None and not (math.isfinite(self.approach_decel_mps2) and self.approach_decel_mps2 > 0):
            raise ValueError(f"approach_decel_mps2: must be > 0 or None, got {self.approach_decel_mps2!r}")
        if not (math.isfinite(self.dock_speed_mps) and self.dock_speed_mps >= 0):
            raise ValueError(f"dock_speed_mps: must be >= 0, got {self.dock_speed_mps!r}")
        if self.hull_heading_step_rad is not None and not (0 < self.hull_heading_step_rad <= math.pi):
            raise ValueError(f"hull_heading_step_rad: must be in (0, pi] or None, got {self.hull_heading_step_rad!r}")
        if not (math.isfinite(self.hull_turn_clearance_m) and self.hull_turn_clearance_m > 0):
            raise ValueError(f"hull_turn_clearance_m: must be > 0, got {self.hull_turn_clearance_m!r}")
        if self.contact_push_clearance_m is not None and not (
                math.isfinite(self.contact_push_clearance_m) and self.contact_push_clearance_m >= 0):
            raise ValueError(f"contact_push_clearance_m: must be >= 0 or None, got {self.contact_push_clearance_m!r}")
        if not (math.isfinite(self.contact_push_undo_rate_per_s) and self.contact_push_undo_rate_per_s >= 0):
            raise ValueError(f"contact_push_undo_rate_per_s: must be >= 0, got {self.contact_push_undo_rate_per_s!r}")
        if self.spacing_tolerance_m is not None and not (math.isfinite(self.spacing_tolerance_m) and self.spacing_tolerance_m >= 0):
            raise ValueError(f"spacing_tolerance_m: must be >= 0 or None, got {self.spacing_tolerance_m!r}")
        if not (0 < self.contact_push_heading_tolerance_rad <= math.pi):
            raise ValueError(
                f"contact_push_heading_tolerance_rad: must be in (0, pi], got {self.contact_push_heading_tolerance_rad!r}")


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """One control evaluation (world frame, SI). ``valid`` is False if any number is not finite."""

    velocity_mps: np.ndarray
    """(2,) the commanded velocity: ``speed_mps`` along ``yaw_rad``."""
    speed_mps: float
    """Forward speed [m/s], >= 0."""
    yaw_rad: float
    """Commanded heading as ENU yaw [rad]."""
    field_velocity_mps: np.ndarray
    """(2,) the limited field velocity before the boat mapping."""
    phi: float
    """The potential at the tug."""
    body_position_m: np.ndarray
    """(2,) the tug in the barge frame."""
    clearance_m: float
    """Hull clearance of the tug's disc (signed distance to the outline minus robot_radius) [m]."""
    neighbours_used: int
    valid: bool
    relay_kept: Any = None
    """What the law keeps for the tug's next evaluation (``compute``'s ``relay_kept``: the capture law's
    kept relayed point with ``relay_keep``), None for other laws or when nothing is kept."""


def body_frame(points_world: np.ndarray, barge: BargeEstimate) -> np.ndarray:
    """``r = R(-psi_b) (p - p_b)`` for points of shape (..., 2)."""
    return rotate(np.asarray(points_world, dtype=float) - barge.position_m, -barge.yaw_rad)


def _body_points(points: np.ndarray, barge: BargeEstimate) -> list[tuple[float, float]]:
    # body_frame of a few points (the own tug, its neighbours) on Python floats, with the same
    # operations as `rotate`: for a handful of points numpy's per-call cost exceeds the arithmetic.
    c, s = math.cos(-barge.yaw_rad), math.sin(-barge.yaw_rad)
    bx, by = barge.position_m.tolist()
    out = []
    for px, py in np.asarray(points, dtype=float).reshape(-1, 2).tolist():
        dx, dy = px - bx, py - by
        out.append((c * dx - s * dy, s * dx + c * dy))
    return out


def law_velocity(
    law: ControlLaw, r_i: np.ndarray, r_n: np.ndarray, hull: Hull, params: FieldParams, attached_n: np.ndarray | None = None,
    announcements_n: list | None = None,
) -> tuple[np.ndarray, float]:
    """Body-frame velocity of robot ``r_i`` with neighbours ``r_n`` (M, 2), and its potential.

    The field at ``r_i`` is evaluated once (the output reports ``phi``), and `laws.velocity_of_one`
    hands it to the law's one-robot form (the paper's law: exactly ``-k grad phi``, then its own
    saturation). A law without that form runs as a batch, own tug first (row 0, never attached), then
    the neighbours with ``attached_n`` (M,) (laws such as ``capture`` treat an attached neighbour as
    one that holds still). ``announcements_n``: what each neighbour announced (the capture law's relay,
    passed through to `laws.velocity_of_one`).
    """
    u, phi, _ = law_steer(law, r_i, r_n, hull, params, attached_n, announcements_n)
    return u, phi


def law_steer(
    law: ControlLaw, r_i: np.ndarray, r_n: np.ndarray, hull: Hull, params: FieldParams, attached_n: np.ndarray | None = None,
    announcements_n: list | None = None, relay_kept: Any = None, t_s: float = 0.0,
) -> tuple[np.ndarray, float, Any]:
    """`law_velocity`, and what the law keeps for the next step (`laws.steer_of_one`: the capture law's
    kept relayed point, from ``relay_kept`` at time ``t_s``; None for other laws)."""
    field = potential(r_i, r_n, hull, params)
    u, kept = steer_of_one(law, r_i, r_n, attached_n, hull, params, field, announcements_n, relay_kept, t_s)
    return u, field[0], kept


def _field_velocity(
    own_position_m: np.ndarray,
    neighbours_m: np.ndarray,
    barge: BargeEstimate,
    hull: Hull,
    field: FieldParams,
    law: ControlLaw,
    params: ControlParams,
    neighbours_attached: np.ndarray | None,
    neighbours_announcements: list | None = None,
    relay_kept: Any = None,
    t_s: float = 0.0,
) -> tuple[np.ndarray, float, np.ndarray, BoundaryPoint, tuple[float, float], Any]:
    # `field_velocity`, plus the hull projection of the tug (compute's clearance reuses it) and the
    # law's own velocity in the barge frame (compute's contact push asks whether the law is done).
    r_i = np.array(_body_points(own_position_m, barge)[0])
    r_n = np.array(_body_points(neighbours_m, barge)) if len(neighbours_m) else np.zeros((0, 2))
    u, phi, kept = law_steer(law, r_i, r_n, hull, field, neighbours_attached, neighbours_announcements, relay_kept, t_s)
    # Saturated before the docking cap, which cuts only the normal part: on a law velocity far above vmax
    # (the capture law's nominal is its gain x the distance, 30 m/s at 10 m) the cut left the part along
    # the hull whole, and 11 m off the barge the tugs set off nearly sideways (-2.81 rad instead of -1.64).
    u = np.array(_within(float(u[0]), float(u[1]), params.vmax_mps))
    bp = hull.closest_boundary_point(r_i)
    ux, uy = docking_limit(u, r_i, hull, field.robot_radius, params, bp).tolist()
    c, s = math.cos(barge.yaw_rad), math.sin(barge.yaw_rad)
    vx, vy = c * ux - s * uy, s * ux + c * uy  # rotate(u, psi_b), on floats
    if params.barge_feedforward:
        (px, py), (bx, by) = np.asarray(own_position_m, dtype=float).tolist(), barge.position_m.tolist()
        (bvx, bvy), r = barge.velocity_mps.tolist(), barge.yaw_rate_radps
        vx, vy = vx + bvx + r * -(py - by), vy + bvy + r * (px - bx)
    vx, vy = _within(vx, vy, params.vmax_mps)
    return np.array([vx, vy]), phi, r_i, bp, (ux, uy), kept


def _within(vx: float, vy: float, limit: float) -> tuple[float, float]:
    """``(vx, vy)`` scaled down to at most ``limit`` in length, direction kept (`laws.saturate` on floats)."""
    speed = math.hypot(vx, vy)
    if speed <= limit:
        return vx, vy
    scale = limit / speed
    return vx * scale, vy * scale


def field_velocity(
    own_position_m: np.ndarray,
    neighbours_m: np.ndarray,
    barge: BargeEstimate,
    hull: Hull,
    field: FieldParams,
    law: ControlLaw,
    params: ControlParams,
    neighbours_attached: np.ndarray | None = None,
) -> tuple[np.ndarray, float, np.ndarray]:
    """The limited world-frame field velocity, the potential, and the tug's body-frame position."""
    v, phi, r_i, _, _, _ = _field_velocity(own_position_m, neighbours_m, barge, hull, field, law, params, neighbours_attached)
    return v, phi, r_i


def docking_limit(
    u: np.ndarray, r_i: np.ndarray, hull: Hull, robot_radius: float, params: ControlParams, boundary: BoundaryPoint | None = None
) -> np.ndarray:
    """Cap the approach speed towards the hull (body frame) so the boat can still stop (module doc, 4).

    ``boundary`` is ``hull.closest_boundary_point(r_i)`` when the caller already has it.
    """
    if params.approach_decel_mps2 is None:
        return u
    bp = hull.closest_boundary_point(r_i) if boundary is None else boundary  # the scalar path: the batched outward_normal costs 40x more
    nx, ny = bp.normal
    approach = -(float(u[0]) * nx + float(u[1]) * ny)
    cap = approach_cap_mps(bp.signed_distance - robot_radius, params)
    if approach <= cap:
        return u
    return u + (approach - cap) * np.array([nx, ny])  # remove the excess along the normal; keep the tangential part


def approach_cap_mps(clearance_m: float, params: ControlParams) -> float:
    """The fastest approach towards the hull from which the boat can still slow to ``dock_speed`` at contact."""
    if params.approach_decel_mps2 is None:
        return math.inf
    return math.sqrt(2.0 * params.approach_decel_mps2 * max(clearance_m, 0.0)) + params.dock_speed_mps


def _into_hull(boundary: BoundaryPoint, barge: BargeEstimate) -> tuple[float, float]:
    """The unit vector into the hull at the tug's closest hull point, world frame: ``-R(psi_b) n``."""
    nx, ny = boundary.normal
    c, s = math.cos(barge.yaw_rad), math.sin(barge.yaw_rad)
    return -(c * nx - s * ny), -(s * nx + c * ny)


def _barge_point_velocity(own: OwnEstimate, barge: BargeEstimate) -> tuple[float, float]:
    """World velocity of the barge's material point under the tug: ``v_b + r_b x (p_i - p_b)``."""
    (px, py), (bx, by) = own.position_m.tolist(), barge.position_m.tolist()
    (bvx, bvy), r = barge.velocity_mps.tolist(), barge.yaw_rate_radps
    return bvx - r * (py - by), bvy + r * (px - bx)


def delivered_approach_limit(
    speed_mps: float, own: OwnEstimate, bow_lever_m: float, boundary: BoundaryPoint, clearance_m: float,
    barge: BargeEstimate, params: ControlParams,
) -> float:
    """The forward speed, cut so that the boat's motion along its *heading* obeys the docking cap (module doc, 6).

    The boat moves along its heading, not along the field velocity: turning near the hull, a tug
    whose field velocity slides along the hull but whose bow points into it closes on the hull at
    ``s cos(angle)``, up to 2.5x the capped normal component (the SITL measured 0.15-0.18 m/s bow
    approach speeds against a 0.10 m/s cap, and barge impacts). The closing speed is taken
    relative to the barge's material point under the tug.
    """
    if params.approach_decel_mps2 is None or speed_mps <= 0.0:
        return speed_mps
    ix, iy = _into_hull(boundary, barge)
    hx, hy = math.cos(own.yaw_rad), math.sin(own.yaw_rad)
    closing = hx * ix + hy * iy
    if closing <= 0.0:
        return speed_mps
    pvx, pvy = _barge_point_velocity(own, barge)
    hull_inward_mps = pvx * ix + pvy * iy
    swing_mps = own.yaw_rate_radps * bow_lever_m * (-hy * ix + hx * iy)  # the bow's turn towards the hull
    cap = approach_cap_mps(clearance_m, params)
    vx, vy = own.velocity_mps.tolist()
    overshoot_mps = max(vx * ix + vy * iy - hull_inward_mps - cap, 0.0)  # the speed loop lagging the plan
    allowed = (cap + hull_inward_mps - max(swing_mps, 0.0) - overshoot_mps) / closing
    limited = min(speed_mps, max(allowed, 0.0))
    return limited if limited >= _ZERO_SPEED_MPS else 0.0


def delivered_spacing_limit(
    speed_mps: float, yaw_cmd_rad: float, own: OwnEstimate, neighbours_m: np.ndarray, field: FieldParams,
    params: ControlParams, neighbours_attached: np.ndarray | None = None,
) -> float:
    """The forward speed, cut so that the boat, moving along its heading while it turns to ``yaw_cmd_rad``,
    can still stop before any neighbour it heads for comes within ``g = dmin - spacing_tolerance / 2`` of
    disc clearance, half the tolerance above the spacing floor (module doc, 8).

    A neighbour counts when the line of the current or of the commanded heading passes it within ``2 rho
    + g``, or when the turn sweeps across it; not when the tug slides past it with that to spare, nor
    along a line that brings the two at most ``_GRAZE_M`` closer (a tug docking beside one).
    The closing speed on it, at the steepest heading of the turn, is capped at ``sqrt(2 a w (gap -
    g))``: ``a`` the docking deceleration, ``w`` the tug's share of the room, 1/2 beside a free
    neighbour (which may be closing too, and limits itself the same way), 1 beside an attached one (which
    holds). Less what the tug's measured closing speed already exceeds that by (the speed loop lagging).
    """
    if params.spacing_tolerance_m is None or params.approach_decel_mps2 is None or speed_mps <= 0.0 or not len(neighbours_m):
        return speed_mps
    # It aims at half the tolerance above the floor: the other half is for what the tug does not see, its own
    # and the neighbour's estimate errors (2-3 cm in the SITL, which left a tug 2 mm inside the floor)
    kept_gap = max(field.dmin - params.spacing_tolerance_m / 2.0, 0.0)
    reach = 2.0 * field.robot_radius + kept_gap
    (px, py), (vx, vy) = own.position_m.tolist(), own.velocity_mps.tolist()
    turn = math.remainder(yaw_cmd_rad - own.yaw_rad, math.tau)
    headings = [(math.cos(a), math.sin(a)) for a in (own.yaw_rad, yaw_cmd_rad)]
    attached = [False] * len(neighbours_m) if neighbours_attached is None else np.asarray(neighbours_attached, dtype=bool).tolist()
    limited = speed_mps
    for (nx, ny), holds in zip(np.asarray(neighbours_m, dtype=float).tolist(), attached):
        wx, wy = nx - px, ny - py
        distance = math.hypot(wx, wy)
        if distance <= 0.0:
            continue
        bearing = math.remainder(math.atan2(wy, wx) - own.yaw_rad, math.tau)
        swept = 0.0 <= bearing * math.copysign(1.0, turn) <= abs(turn)  # the turn passes through the neighbour's bearing
        closest = min(distance - _GRAZE_M, reach)
        threat = swept or any(wx * hx + wy * hy > 0.0 and abs(wx * hy - wy * hx) < closest for hx, hy in headings)
        if not threat:
            continue
        closing = 1.0 if swept else max((wx * hx + wy * hy) / distance for hx, hy in headings)
        share = 1.0 if holds else 0.5
        cap = math.sqrt(2.0 * params.approach_decel_mps2 * share * max(distance - reach, 0.0))
        overshoot_mps = max((vx * wx + vy * wy) / distance - cap, 0.0)
        limited = min(limited, max(cap - overshoot_mps, 0.0) / closing)
    return limited if limited >= _ZERO_SPEED_MPS else 0.0


def limit_turn_near_hull(yaw_cmd_rad: float, current_yaw_rad: float, clearance_m: float, params: ControlParams) -> float:
    """The commanded heading, at most a clearance-dependent step from the current one (module doc, 6)."""
    step0 = params.hull_heading_step_rad
    if step0 is None or clearance_m >= params.hull_turn_clearance_m:
        return yaw_cmd_rad
    step = step0 + (math.pi - step0) * max(clearance_m, 0.0) / params.hull_turn_clearance_m
    error = math.remainder(yaw_cmd_rad - current_yaw_rad, math.tau)
    if abs(error) <= step:
        return yaw_cmd_rad
    return math.remainder(current_yaw_rad + math.copysign(step, error), math.tau)


def contact_push(
    law_velocity: tuple[float, float], boundary: BoundaryPoint, clearance_m: float, own: OwnEstimate,
    barge: BargeEstimate, params: ControlParams,
) -> tuple[float, float] | None:
    """``(forward speed, heading)`` that finishes a docking the law has left to the boat, or None (module doc, 7).

    ``law_velocity`` is the law's (docking-limited) velocity in the barge frame. The law is done when it
    does not move the tug along the hull, nor away from it; except that once the disc overlaps the hull
    (clearance < 0) an outward part up to ``contact_push_undo_rate_per_s`` x the overlap (plus
    ``heading_hold_speed``) is ignored: that is the law undoing a penetration of the disc, which for a boat
    is room the bow has not reached yet (a boat backing out of it, side-on, turned round and docked 5 s
    later in a live run), not a climb to a lane (0.3 m/s). No push when the barge's material point under
    the tug moves at ``heading_hold_speed`` or more: the pushed command has no barge feed-forward, and a tug
    turning in place beside a drifting barge would slide along it.
    """
    band = params.contact_push_clearance_m
    if band is None or clearance_m > band:
        return None
    hold = params.heading_hold_speed_mps
    if math.hypot(*_barge_point_velocity(own, barge)) >= hold:
        return None
    nx, ny = boundary.normal
    ux, uy = law_velocity
    outward = ux * nx + uy * ny
    along = math.hypot(ux - outward * nx, uy - outward * ny)
    if along >= hold or outward >= hold + params.contact_push_undo_rate_per_s * max(-clearance_m, 0.0):
        return None
    ix, iy = _into_hull(boundary, barge)
    into_hull = math.atan2(iy, ix)
    aligned = abs(math.remainder(into_hull - own.yaw_rad, math.tau)) <= params.contact_push_heading_tolerance_rad
    return (min(params.dock_speed_mps, params.vmax_mps) if aligned else 0.0), into_hull


def boat_command(v: np.ndarray, current_yaw_rad: float, params: ControlParams) -> tuple[float, float]:
    """``(forward speed, heading as ENU yaw)`` for field velocity ``v`` (module doc, step 5)."""
    vx, vy = float(v[0]), float(v[1])
    speed = math.hypot(vx, vy)
    yaw_cmd = math.atan2(vy, vx) if speed >= params.heading_hold_speed_mps and speed > 0.0 else current_yaw_rad
    along = vx * math.cos(current_yaw_rad) + vy * math.sin(current_yaw_rad)
    forward = min(max(along, 0.0), speed)
    return (forward if forward >= _ZERO_SPEED_MPS else 0.0), yaw_cmd


def compute(
    own: OwnEstimate,
    barge: BargeEstimate,
    neighbours_m: np.ndarray,
    hull: Hull,
    field: FieldParams,
    law: ControlLaw,
    params: ControlParams,
    neighbours_attached: np.ndarray | None = None,
    neighbours_announcements: list | None = None,
    relay_kept: Any = None,
    t_s: float = 0.0,
) -> ControlOutput:
    """Evaluate the field for ``own`` and turn it into a boat command (``neighbours_announcements``: per
    neighbour its relay announcement, `law_velocity`; ``relay_kept``: the previous output's
    :attr:`ControlOutput.relay_kept`, at time ``t_s`` [s], `law_steer`).

    Non-finite inputs (an estimate gone bad) give an output with ``valid=False`` and zeros, without
    evaluating the field (which refuses NaN).
    """
    neighbours_m = np.asarray(neighbours_m, dtype=float)
    scalars = (*own.position_m.tolist(), own.yaw_rad, *barge.position_m.tolist(), barge.yaw_rad, barge.yaw_rate_radps,
               *barge.velocity_mps.tolist())
    if not (all(map(math.isfinite, scalars)) and np.isfinite(neighbours_m).all()):
        zero = np.zeros(2)
        return ControlOutput(velocity_mps=zero, speed_mps=0.0, yaw_rad=0.0, field_velocity_mps=zero, phi=math.nan,
                             body_position_m=zero, clearance_m=math.nan, neighbours_used=len(neighbours_m), valid=False)
    v, phi, r_i, bp, u, kept = _field_velocity(own.position_m, neighbours_m, barge, hull, field, law, params,
                                               neighbours_attached, neighbours_announcements, relay_kept, t_s)
    clearance = bp.signed_distance - field.robot_radius  # = hull.signed_distance(r_i): the same projection
    pushed = contact_push(u, bp, clearance, own, barge, params)
    speed, yaw = boat_command(v, own.yaw_rad, params) if pushed is None else pushed
    speed = delivered_approach_limit(speed, own, field.robot_radius, bp, clearance, barge, params)
    speed = delivered_spacing_limit(speed, yaw, own, neighbours_m, field, params, neighbours_attached)
    if speed > 0.0:  # turning in place cannot touch the barge: the hull outline lies inside the disc
        yaw = limit_turn_near_hull(yaw, own.yaw_rad, clearance, params)
    cmd = np.array([speed * math.cos(yaw), speed * math.sin(yaw)])
    numbers = (speed, yaw, phi, clearance, float(cmd[0]), float(cmd[1]), float(v[0]), float(v[1]))
    valid = all(map(math.isfinite, numbers)) and speed <= params.vmax_mps * (1 + 1e-9)
    return ControlOutput(
        velocity_mps=cmd,
        speed_mps=speed,
        yaw_rad=yaw,
        field_velocity_mps=v,
        phi=phi,
        body_position_m=r_i,
        clearance_m=clearance,
        neighbours_used=len(neighbours_m),
        valid=valid,
        relay_kept=kept,
    )

