"""Batched kinematic simulation of the paper's model: ``dr_i/dt = u_i`` for many trials at once.

State: positions ``(T, N, 2)`` in the hull body frame (T independent trials of N robots) and an attached
mask ``(T, N)``. Each step, for the trials still running:

1. the law gives velocities for all free robots of all trials in one call (trials kept apart by group ids,
   :func:`tugswarm.core.laws.grouped_potential`); attached robots get zero and hold their position, but
   still act as neighbours;
2. the per-robot speed limit saturates them (direction kept);
3. **step rule** (why a robot can never pass through another, the hull or the workspace wall): the
   displacement ``u dt`` of each robot is shortened, direction kept, to at most ``step_fraction`` (< 1/2)
   of its *clearance* ``c_i = min(|r_i - r_j| - 2 rho over its trial, sd(r_i) - rho, R - |r_i| - rho)``
   (``sd`` the distance to the hull, or a cheaper lower bound of it far from the hull: ``_hull_clearance``).
   Two robots approaching each other then close their gap by at most ``2 * step_fraction * gap < gap``
   during the step (the relative motion is a straight segment), and distances to the convex hull and to the
   wall are 1-Lipschitz, so no clearance reaches zero at any instant of a step. Where the rule is active it
   acts as a local speed limit ``step_fraction * c_i / dt``; elsewhere the step is plain explicit Euler;
4. a free robot whose hull clearance ``sd - rho`` is within ``capture_tolerance_m`` is attached from then on.

A law with an ``announce`` method (the ``capture`` law's relay: attached robots announce free landing
points they see) announces every ``announce_period_s`` from the state of that step, and the law hears
those announcements (``velocities(..., announcements=...)``) from ``announce_delay_s`` later (at least the
next step) until newer ones arrive: never the same step's, as a daemon hears its neighbours' one state
message late.

Per recorded step it keeps, per trial, ``sum_i phi_i`` (the paper's potential, whatever the law), the
max-transfer ``q`` over attached robots (eq. 7), its smooth form ``sum |rbar_i|``, the minimum pair
distance and the number attached. Over the whole run it tracks the minimum pair distance, collisions (a
pair closer than ``2 rho``, a robot overlapping the hull, a robot outside the workspace; counted as
distinct (robot, kind) and (pair) events per trial) and the time to grasp (all attached; NaN if never).

Pure: no clock, no randomness (start positions are an input).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tugswarm.core.field_params import FieldParams
from tugswarm.core.geometry import Hull
from tugswarm.core.grasp import max_transfer
from tugswarm.core.laws import ControlLaw, grouped_potential, saturate

__all__ = ["SwarmParams", "SwarmResult", "pair_distances", "random_starts", "simulate"]


@dataclass(frozen=True, slots=True)
class SwarmParams:
    """Integration and bookkeeping settings of :func:`simulate`."""

    dt_s: float = 0.05
    """Integration step [s]."""
    horizon_s: float = 300.0
    """Simulated time per trial [s]."""
    capture_tolerance_m: float = 0.02
    """Hull clearance at which a robot is attached [m]."""
    speed_limit_mps: float | None = None
    """Robot speed limit [m/s] (all robots; :func:`simulate` also takes a per-robot array); None = none."""
    step_fraction: float = 0.25
    """Largest displacement per step as a fraction of the robot's clearance; < 0.5 (module doc)."""
    record_every: int = 1
    """Record the traces every this many steps (the first and last states are always recorded)."""
    record_positions: bool = False
    """Keep the positions at every recorded step (for trajectory figures)."""
    stop_when_grasped: bool = True
    """Stop stepping a trial once all its robots are attached (its state cannot change any more)."""
    stall_speed_mps: float | None = None
    """Also stop a trial once every free robot moves slower than this (a stall: at that speed it cannot
    travel more than ``stall_speed_mps * horizon_s`` in the rest of the run); None = never."""
    announce_period_s: float = 0.1
    """A law that announces (``law.announce``: the ``capture`` law's relay) announces from the state every
    this long, as a tug daemon publishes its state (10 Hz) [s]."""
    announce_delay_s: float = 0.1
    """An announcement is heard this long after the state it was computed from, at least one step: a
    daemon hears it with its tug's next state message, one state period late [s]. With the defaults and
    ``dt_s = 0.05`` the robots steer by announcements 0.10-0.15 s old."""

    def __post_init__(self) -> None:
        for name in ("dt_s", "horizon_s", "capture_tolerance_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")
        if self.speed_limit_mps is not None and not self.speed_limit_mps > 0:
            raise ValueError(f"speed_limit_mps: must be > 0 or None, got {self.speed_limit_mps}")
        if not 0.0 < self.step_fraction < 0.5:
            raise ValueError(f"step_fraction: must be in (0, 0.5), got {self.step_fraction}")
        if self.stall_speed_mps is not None and not self.stall_speed_mps > 0:
            raise ValueError(f"stall_speed_mps: must be > 0 or None, got {self.stall_speed_mps}")
        if self.record_every < 1:
            raise ValueError(f"record_every: must be >= 1, got {self.record_every}")
        for name in ("announce_period_s", "announce_delay_s"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name}: must be finite and >= 0, got {getattr(self, name)}")

    @property
    def steps(self) -> int:
        return int(np.ceil(self.horizon_s / self.dt_s - 1e-9))


@dataclass(frozen=True, slots=True, eq=False)
class SwarmResult:
    """What :func:`simulate` measured; arrays are indexed ``[trial]`` or ``[record, trial]``."""

    t_s: NDArray[np.float64]
    """(K,) recorded times [s]."""
    phi_sum: NDArray[np.float64]
    """(K, T) ``sum_i phi_i`` (the paper's potential) per recorded step."""
    q: NDArray[np.float64]
    """(K, T) max-transfer ``q`` over the attached robots (eq. 7) [m]."""
    q_smooth: NDArray[np.float64]
    """(K, T) smooth form ``sum_i |rbar_i|`` over all robots [m]."""
    min_pair_distance: NDArray[np.float64]
    """(K, T) smallest centre distance between two robots of a trial [m]."""
    attached_count: NDArray[np.int64]
    """(K, T) robots attached."""
    positions: NDArray[np.float64] | None
    """(K, T, N, 2) recorded positions when ``record_positions``, else None."""
    final_positions: NDArray[np.float64]
    """(T, N, 2) positions at the end."""
    attached: NDArray[np.bool_]
    """(T, N) attached at the end."""
    attach_time_s: NDArray[np.float64]
    """(T, N) time each robot was attached [s] (NaN: never)."""
    time_to_grasp_s: NDArray[np.float64]
    """(T,) time the last robot attached [s] (NaN: not all attached within the horizon)."""
    run_min_pair_distance: NDArray[np.float64]
    """(T,) smallest pair distance over the whole run, every step [m]."""
    collisions: NDArray[np.int64]
    """(T,) distinct collision events (pairs closer than 2 rho; robots in the hull; robots out of the workspace)."""
    steps: int
    """Steps taken by the longest-running trial."""


def pair_distances(positions: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, N, N) centre distances within each trial, ``inf`` on the diagonal."""
    x, y = positions[..., 0], positions[..., 1]
    dx = x[:, :, None] - x[:, None, :]
    dy = y[:, :, None] - y[:, None, :]
    dist = np.sqrt(dx * dx + dy * dy)
    n = positions.shape[1]
    dist[:, np.arange(n), np.arange(n)] = np.inf
    return dist


def _hull_clearance(hull: Hull, points: NDArray[np.float64], exact_below: float) -> NDArray[np.float64]:
    """Signed distance to the hull where it matters, a lower bound of it elsewhere.

    ``max_k (p - v_k) . n_k`` over the edges is the signed distance inside the hull and a lower bound
    outside (exact off the vertices' normal cones), at a fraction of the projection's cost. Where it is
    ``<= exact_below`` (capture and hull-collision tests) the exact signed distance replaces it, so the
    tests are exact and the step rule only ever sees a clearance that is not larger than the true one.
    """
    v, nrm = hull.vertices, hull.normals
    bound = ((points[:, None, :] - v[None]) * nrm[None]).sum(axis=2).max(axis=1)
    near = bound <= exact_below
    if near.any():
        bound[near] = hull.signed_distance(points[near])
    return bound


def random_starts(
    rng: np.random.Generator,
    trials: int,
    robots: int,
    hull: Hull,
    params: FieldParams,
    centre_m: tuple[float, float] = (0.0, 0.0),
    radii_m: tuple[float, float] = (2.0, 3.0),
    spacing_m: float | None = None,
    max_draws: int = 10_000,
) -> NDArray[np.float64]:
    """(T, N, 2) random start positions, uniform by area in an annulus, every start free.

    Robots are placed one after the other (all trials at once): a draw is kept when its centre is at least
    ``spacing_m`` (default ``dmin``) plus ``2 rho`` from the robots already placed in its trial, at least
    ``spacing_m`` plus ``rho`` clear of the hull, and ``rho`` inside the workspace wall; rejected draws are
    redrawn. The same ``rng`` state gives the same starts.

    Raises:
        ValueError: naming ``radii_m`` when the region cannot hold the robots (``max_draws`` rounds failed).
    """
    spacing = params.dmin if spacing_m is None else float(spacing_m)
    rho = params.robot_radius
    inner, outer = radii_m
    cx, cy = centre_m
    out = np.zeros((trials, robots, 2))
    for k in range(robots):
        todo = np.arange(trials)
        for _ in range(max_draws):
            r = np.sqrt(rng.uniform(inner * inner, outer * outer, len(todo)))
            a = rng.uniform(0.0, 2.0 * np.pi, len(todo))
            p = np.column_stack((cx + r * np.cos(a), cy + r * np.sin(a)))
            ok = hull.signed_distance(p) - rho >= spacing
            ok &= np.hypot(p[:, 0], p[:, 1]) + rho < params.workspace_radius
            if k:
                prev = out[todo, :k]
                gap = np.hypot(prev[..., 0] - p[:, None, 0], prev[..., 1] - p[:, None, 1]).min(axis=1)
                ok &= gap >= spacing + 2 * rho
            out[todo[ok], k] = p[ok]
            todo = todo[~ok]
            if not len(todo):
                break
        else:
            raise ValueError(f"radii_m: could not place robot {k + 1} of {robots} in the start region "
                             f"{list(radii_m)} around {list(centre_m)} after {max_draws} draws")
    return out


def _records(pos: NDArray[np.float64], attached: NDArray[np.bool_], hull: Hull, params: FieldParams,
             dist: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    t, n = pos.shape[:2]
    flat = pos.reshape(-1, 2)
    groups = np.repeat(np.arange(t), n)
    phi, _ = grouped_potential(flat, hull, params, groups if t > 1 else None)
    rbar = hull.closest_boundary_points(flat).point.reshape(t, n, 2)
    q = np.asarray(max_transfer(pos, attached), dtype=float).reshape(t)
    q_smooth = np.hypot(rbar[..., 0], rbar[..., 1]).sum(axis=1)
    return phi.reshape(t, n).sum(axis=1), q, q_smooth, dist.min(axis=(1, 2)), attached.sum(axis=1)


def simulate(
    start_positions: ArrayLike,
    hull: Hull,
    params: FieldParams,
    law: ControlLaw,
    sim: SwarmParams,
    speed_limit_mps: ArrayLike | None = None,
) -> SwarmResult:
    """Run the kinematic swarm from ``start_positions`` for ``sim.horizon_s``.

    Args:
        start_positions: (N, 2) one trial or (T, N, 2) trials, in the hull body frame [m].
        hull: the object.
        params: field parameters (validated against the hull by the caller).
        law: the control law (:mod:`tugswarm.core.laws`).
        sim: integration settings.
        speed_limit_mps: optional per-robot speed limits (N,) [m/s], combined (minimum) with
            ``sim.speed_limit_mps``.

    Returns:
        A :class:`SwarmResult` (trial axis kept even for a single (N, 2) start).

    Raises:
        ValueError: naming ``start_positions`` when a start is not free (overlaps a robot or the hull, or
            lies outside the workspace).
    """
    pos = np.array(start_positions, dtype=float)
    if pos.ndim == 2:
        pos = pos[None]
    if pos.ndim != 3 or pos.shape[2] != 2:
        raise ValueError(f"start_positions: must be (N, 2) or (T, N, 2), got {pos.shape}")
    trials, n = pos.shape[:2]
    rho, radius = params.robot_radius, params.workspace_radius
    limit = np.full(n, np.inf)
    if sim.speed_limit_mps is not None:
        limit[:] = sim.speed_limit_mps
    if speed_limit_mps is not None:
        limit = np.minimum(limit, np.broadcast_to(np.asarray(speed_limit_mps, dtype=float), (n,)))

    dist = pair_distances(pos)
    sd = hull.signed_distance(pos.reshape(-1, 2)).reshape(trials, n)
    if np.any(dist <= 2 * rho) or np.any(sd - rho <= 0) or np.any(np.hypot(pos[..., 0], pos[..., 1]) + rho >= radius):
        raise ValueError("start_positions: every robot must start clear of the others, the hull and the wall")

    attached = sd - rho <= sim.capture_tolerance_m
    attach_time = np.where(attached, 0.0, np.nan)
    run_min = dist.min(axis=(1, 2))
    pair_hit = np.zeros((trials, n, n), dtype=bool)
    hull_hit = np.zeros((trials, n), dtype=bool)
    wall_hit = np.zeros((trials, n), dtype=bool)

    rec_t: list[float] = []
    rec: list[tuple[NDArray[np.float64], ...]] = []
    rec_pos: list[NDArray[np.float64]] = []

    def record(t: float) -> None:
        rec_t.append(t)
        rec.append(_records(pos, attached, hull, params, dist))
        if sim.record_positions:
            rec_pos.append(pos.copy())

    record(0.0)
    steps = sim.steps
    stop_speed = 0.0 if sim.stall_speed_mps is None else sim.stall_speed_mps  # speed < 0: never
    stalled = np.zeros(trials, dtype=bool)
    taken = 0
    announce = getattr(law, "announce", None)
    period = max(1, int(round(sim.announce_period_s / sim.dt_s)))
    delay = max(1, int(np.ceil(sim.announce_delay_s / sim.dt_s - 1e-9)))
    queue: deque[tuple[int, Any]] = deque()  # (first step that hears it, announcements of every robot)
    heard: Any = None
    kept: Any = None  # each robot's kept relayed point (a law with relay_keep)
    steer = getattr(law, "steer", None)  # a law that also says what each robot keeps for its next step
    for step in range(1, steps + 1):
        running = ~stalled
        if sim.stop_when_grasped:
            running &= ~attached.all(axis=1)
        if not running.any():
            break
        idx = np.flatnonzero(running)
        sub, sub_att, d_sub, sd_sub = pos[idx], attached[idx], dist[idx], sd[idx]
        ta = len(idx)
        flat = sub.reshape(-1, 2)
        groups = np.repeat(np.arange(ta, dtype=np.int64), n) if ta > 1 else None
        rows = (idx[:, None] * n + np.arange(n)[None, :]).reshape(-1)
        if announce is not None and (step - 1) % period == 0:  # from this step's state, heard later
            made = announce(flat, sub_att.reshape(-1), hull, params, groups, None if heard is None else heard.take(rows))
            if made is None:
                announce = None  # the law does not announce (the capture law without its relay)
            else:
                base = queue[-1][1] if queue else heard
                base = type(made).none(trials * n) if base is None else base
                queue.append((step + delay, base.put(rows, made)))
        while queue and queue[0][0] <= step:
            heard = queue.popleft()[1]
        if heard is None:
            vel = law.velocities(flat, sub_att.reshape(-1), hull, params, groups)
        elif steer is None:
            vel = law.velocities(flat, sub_att.reshape(-1), hull, params, groups, announcements=heard.take(rows))
        else:
            vel, kept_now = steer(flat, sub_att.reshape(-1), hull, params, groups, heard.take(rows),
                                  None if kept is None else kept.take(rows), (step - 1) * sim.dt_s)
            if kept_now is not None:
                kept = (type(kept_now).none(trials * n) if kept is None else kept).put(rows, kept_now)
        if np.isfinite(limit).any():
            vel = saturate(vel, np.tile(limit, ta))
        vel = vel.reshape(ta, n, 2)
        vel[sub_att] = 0.0
        move = vel * sim.dt_s
        # step rule: at most step_fraction of the clearance to the nearest obstacle (module doc)
        wall = radius - np.hypot(sub[..., 0], sub[..., 1]) - rho
        clearance = np.minimum(np.minimum(d_sub.min(axis=2) - 2 * rho, sd_sub - rho), wall)
        length = np.hypot(move[..., 0], move[..., 1])
        cap = sim.step_fraction * np.maximum(clearance, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            shrink = np.where(length > cap, cap / length, 1.0)
        sub = sub + move * shrink[..., None]
        pos[idx] = sub
        t_now = step * sim.dt_s
        # bookkeeping: capture, collisions, minimum distance (and the next step's clearances)
        sd_new = _hull_clearance(hull, sub.reshape(-1, 2), rho + sim.capture_tolerance_m).reshape(ta, n)
        d_new = pair_distances(sub)
        sd[idx], dist[idx] = sd_new, d_new
        newly = ~sub_att & (sd_new - rho <= sim.capture_tolerance_m)
        if newly.any():
            attached[idx] = sub_att | newly
            at = attach_time[idx]
            at[newly] = t_now
            attach_time[idx] = at
        run_min[idx] = np.minimum(run_min[idx], d_new.min(axis=(1, 2)))
        pair_hit[idx] |= d_new <= 2 * rho
        hull_hit[idx] |= sd_new - rho < 0
        wall_hit[idx] |= np.hypot(sub[..., 0], sub[..., 1]) + rho > radius
        speed = np.where(attached[idx], 0.0, np.hypot(vel[..., 0], vel[..., 1]) * shrink).max(axis=1)
        stalled[idx] = speed < stop_speed
        taken = step
        if step % sim.record_every == 0 or step == steps:
            record(t_now)
    if rec_t[-1] != taken * sim.dt_s:
        record(taken * sim.dt_s)

    grasp = np.where(attached.all(axis=1), np.nanmax(np.where(attached, attach_time, -np.inf), axis=1), np.nan)
    collisions = pair_hit.sum(axis=(1, 2)) // 2 + hull_hit.sum(axis=1) + wall_hit.sum(axis=1)
    stacked = [np.stack([r[k] for r in rec]) for k in range(5)]
    return SwarmResult(
        t_s=np.asarray(rec_t),
        phi_sum=stacked[0],
        q=stacked[1],
        q_smooth=stacked[2],
        min_pair_distance=stacked[3],
        attached_count=stacked[4].astype(np.int64),
        positions=np.stack(rec_pos) if sim.record_positions else None,
        final_positions=pos,
        attached=attached,
        attach_time_s=attach_time,
        time_to_grasp_s=grasp,
        run_min_pair_distance=run_min,
        collisions=collisions.astype(np.int64),
        steps=taken,
    )
