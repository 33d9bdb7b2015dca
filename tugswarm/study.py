"""``tugswarm study CONFIG --trials N --seed S [--json] [--laws a,b]``: Monte Carlo over random starts.

Every law runs on the *same* start positions (drawn once from ``numpy.random.default_rng(seed)`` in the
config's ``[kinematic]`` start region), all trials batched into one kinematic simulation per law
(:func:`tugswarm.core.swarm.simulate`). Per law it reports: capture rate (fraction of robots attached at
the horizon), collisions (trials with any collision event, and the events), the minimum pair distance,
the time-to-grasp distribution over the trials that grasped (the others counted apart), and the final
max-transfer ``q`` (of the robot centres) as a ratio of the central optimum for the same hull, robot count,
``dmin`` and ``robot_radius`` (:func:`tugswarm.core.grasp.optimal_grasp`: centres on the hull's offset curve,
``dmin + 2 robot_radius`` apart). Spacing: the smallest pair clearance (centre distance - 2 robot_radius)
against the floor ``dmin - controller.spacing_tolerance_m`` (``spacing_violations``: trials below it). With a
speed limit it also reports time to grasp against the straight-line bound
``max_i (distance-to-hull_i - robot_radius - capture_tolerance) / vmax``.

The text table (``min clr``, ``floor``, ``t/bound``: median [q10, q90], ``q/q*``: mean, median, min, q10)
is a digest of the ``--json`` rows.

This is an imperative shell: it reads the config, the clock (wall time) and prints.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from typing import Any

import numpy as np

from tugswarm.config import ConfigError, FleetConfig, apply_overrides, load_config
from tugswarm.core.grasp import optimal_grasp
from tugswarm.core.laws import LAWS, ControlLaw
from tugswarm.core.swarm import SwarmParams, SwarmResult, random_starts, simulate

__all__ = ["PHI_RTOL", "law_row", "main", "run_study", "start_positions", "summarise", "swarm_params"]

PHI_RTOL = 1e-12
"""A step raises ``sum phi`` only if it rises by more than this, relative (rounding makes a flat sum wobble)."""


def swarm_params(cfg: FleetConfig, *, horizon_s: float | None = None, record_every: int | None = None,
                 record_positions: bool = False) -> SwarmParams:
    """The simulation settings of a config's ``[kinematic]`` and ``[controller]`` sections."""
    kin = cfg.kinematic
    horizon = kin.horizon_s if horizon_s is None else horizon_s
    steps = int(math.ceil(horizon / kin.dt_s - 1e-9))
    return SwarmParams(
        dt_s=kin.dt_s,
        horizon_s=horizon,
        capture_tolerance_m=cfg.controller.capture_tolerance_m,
        speed_limit_mps=kin.speed_limit_mps,
        step_fraction=kin.step_fraction,
        record_every=max(steps, 1) if record_every is None else record_every,
        record_positions=record_positions,
        stall_speed_mps=kin.stall_speed_mps,
    )


def start_positions(cfg: FleetConfig, trials: int, seed: int) -> np.ndarray:
    """(T, N, 2) starts in the barge body frame: random in the start region, or the tugs' own starts.

    Raises:
        ConfigError: naming ``kinematic.robots`` when there are neither robots nor tugs.
    """
    kin = cfg.kinematic
    if kin.robots > 0:
        try:
            return random_starts(np.random.default_rng(seed), trials, kin.robots, cfg.hull, cfg.field,
                                 kin.start_centre_m, kin.start_radii_m, kin.start_spacing_m)
        except ValueError as err:
            raise ConfigError(cfg.source, "kinematic.start_radii_m", str(err).partition(": ")[2]) from None
    if not cfg.tugs:
        raise ConfigError(cfg.source, "kinematic.robots", "is 0 and the config has no [[tugs]] to start from")
    yaw = cfg.barge.start_yaw_deg * math.pi / 180.0
    world = np.array([t.start_xy_m for t in cfg.tugs], dtype=float) - np.array(cfg.barge.start_xy_m)
    c, s = math.cos(yaw), math.sin(yaw)
    body = world @ np.array([[c, -s], [s, c]])  # R(-psi) applied to row vectors
    return np.repeat(body[None], trials, axis=0)


def _quantiles(values: np.ndarray) -> dict[str, float | None]:
    if values.size == 0:
        return {"mean": None, "min": None, "q10": None, "median": None, "q90": None, "max": None}
    q10, median, q90 = np.quantile(values, [0.1, 0.5, 0.9])
    return {"mean": float(values.mean()), "min": float(values.min()), "q10": float(q10),
            "median": float(median), "q90": float(q90), "max": float(values.max())}


def summarise(law: str, result: SwarmResult, starts: np.ndarray, cfg: FleetConfig, q_opt: float,
              sim: SwarmParams, final_velocities: np.ndarray) -> dict[str, Any]:
    """One law's study row (the ``--json`` object); ``final_velocities`` (T, N, 2): the law at the end."""
    trials, robots = result.attached.shape
    grasp = result.time_to_grasp_s
    grasped = grasp[np.isfinite(grasp)]
    q_final = result.q[-1]
    final_d = result.min_pair_distance[-1]
    row: dict[str, Any] = {
        "law": law,
        "trials": int(trials),
        "robots": int(robots),
        "capture_rate": float(result.attached.mean()),
        "attached_per_trial": _quantiles(result.attached.sum(axis=1).astype(float)),
        "all_attached_trials": int(np.isfinite(grasp).sum()),
        "collisions": int((result.collisions > 0).sum()),
        "collision_events": int(result.collisions.sum()),
        "min_pair_distance": float(result.run_min_pair_distance.min()),
        "min_pair_distance_per_trial": _quantiles(result.run_min_pair_distance),
        "final_min_spacing": _quantiles(final_d),
        "dmin": cfg.field.dmin,
        "robot_radius": cfg.field.robot_radius,
        "min_pair_clearance": float(result.run_min_pair_distance.min()) - 2.0 * cfg.field.robot_radius,
        "spacing_floor_m": cfg.field.dmin - cfg.controller.spacing_tolerance_m,
        "spacing_violations": int((result.run_min_pair_distance - 2.0 * cfg.field.robot_radius
                                   < cfg.field.dmin - cfg.controller.spacing_tolerance_m).sum()),
        "time_to_grasp_s": {**_quantiles(grasped), "grasped": int(grasped.size), "never": int(trials - grasped.size)},
        "q_final": _quantiles(q_final),
        "q_optimum": q_opt,
        "q_ratio": _quantiles(q_final / q_opt),
        "horizon_s": sim.horizon_s,
        "dt_s": sim.dt_s,
        "steps": int(result.steps),
    }
    free = ~result.attached
    if free.any():  # where the robots that never reached the hull ended, and how fast they still move
        final = result.final_positions
        proj = cfg.hull.closest_boundary_points(final.reshape(-1, 2))
        on_vertex = ~proj.on_edge.reshape(trials, robots)
        hull_d = cfg.hull.distance(final.reshape(-1, 2)).reshape(trials, robots)
        speeds = np.hypot(*final_velocities.reshape(-1, 2).T).reshape(trials, robots)
        row["free_robots"] = {
            "count": int(free.sum()),
            "projecting_on_a_vertex": float(on_vertex[free].mean()),
            "hull_distance_m": _quantiles(hull_d[free]),
            "speed_mps": _quantiles(speeds[free]),
        }
    if sim.record_every == 1:  # every step recorded (--check-phi): is sum phi_i monotone in each trial?
        phi = result.phi_sum
        rises = np.diff(phi, axis=0)
        rising = rises > PHI_RTOL * np.abs(phi[:-1])
        row["phi_monotone_trials"] = int((~rising.any(axis=0)).sum())
        row["phi_total_rise"] = _quantiles(np.where(rising, rises, 0.0).sum(axis=0))
        row["phi_total_fall"] = _quantiles(phi[0] - phi[-1])
    if sim.speed_limit_mps is not None:
        dist = cfg.hull.distance(starts.reshape(-1, 2)).reshape(starts.shape[:2]) - cfg.field.robot_radius
        bound = np.maximum(dist - sim.capture_tolerance_m, 0.0).max(axis=1) / sim.speed_limit_mps
        ok = np.isfinite(grasp)
        row["straight_line_bound_s"] = _quantiles(bound)
        row["time_to_grasp_over_bound"] = _quantiles(grasp[ok] / np.maximum(bound[ok], 1e-12))
    return row


def law_row(name: str, law: ControlLaw, starts: np.ndarray, cfg: FleetConfig, q_opt: float, sim: SwarmParams) -> dict[str, Any]:
    """Simulate ``law`` on ``starts`` and summarise it (the study row, without seed, digest and times)."""
    result = simulate(starts, cfg.hull, cfg.field, law, sim)
    trials, robots = result.attached.shape
    groups = np.repeat(np.arange(trials), robots) if trials > 1 else None
    final_v = law.velocities(result.final_positions.reshape(-1, 2), result.attached.reshape(-1), cfg.hull,
                             cfg.field, groups)
    return summarise(name, result, starts, cfg, q_opt, sim, final_v.reshape(trials, robots, 2))


def run_study(cfg: FleetConfig, trials: int, seed: int, laws: list[str], *,
              horizon_s: float | None = None, check_phi: bool = False) -> list[dict[str, Any]]:
    """Run every law on the same ``trials`` random starts; one summary row per law (with wall time).

    ``check_phi`` records ``sum phi_i`` at every step (about twice the cost) and adds its monotonicity.
    """
    starts = start_positions(cfg, trials, seed)
    sim = swarm_params(cfg, horizon_s=horizon_s, record_every=1 if check_phi else None)
    q_opt = optimal_grasp(cfg.hull, starts.shape[1], cfg.field.dmin, cfg.field.robot_radius).q
    digest = hashlib.sha256(np.ascontiguousarray(starts).tobytes()).hexdigest()[:16]  # same trials for every law
    rows = []
    for name in laws:
        began, cpu = time.perf_counter(), time.process_time()
        row = law_row(name, cfg.controller.build_law(name), starts, cfg, q_opt, sim)
        wall = time.perf_counter() - began
        row["seed"] = seed
        row["starts_digest"] = digest
        row["wall_time_s"] = wall
        row["cpu_time_s"] = time.process_time() - cpu
        rows.append(row)
    return rows


def _fmt(x: float | None, spec: str = ".3f") -> str:
    return "-" if x is None else format(x, spec)


def _spread(d: dict[str, Any] | None, spec: str) -> str:
    """``median [q10, q90]`` of a quantile dict (``-`` when absent or empty)."""
    if not d or d.get("median") is None:
        return "-"
    return f"{d['median']:{spec}} [{d['q10']:{spec}}, {d['q90']:{spec}}]"


def _table(rows: list[dict[str, Any]]) -> str:
    """The text report: one line per law, at most 130 columns (every number is also in ``--json``)."""
    head = (f"{'law':<8} {'trials':>6} {'capture':>7} {'grasped':>7} {'coll':>5} {'min clr':>7} {'floor':>6} "
            f"{'t_grasp s [q10,q90]':>18} {'t/bound [q10,q90]':>18} {'q/q*':>6} {'median':>6} {'min':>6} {'q10':>6} "
            f"{'wall s':>7}")
    lines = [head]
    for r in rows:
        q = r["q_ratio"]
        lines.append(
            f"{r['law']:<8} {r['trials']:>6} {r['capture_rate']:>7.4f} {r['all_attached_trials']:>7} "
            f"{r['collisions']:>5} {r['min_pair_clearance']:>7.3f} {r['spacing_floor_m']:>6.3f} "
            f"{_spread(r['time_to_grasp_s'], '.1f'):>18} {_spread(r.get('time_to_grasp_over_bound'), '.2f'):>18} "
            f"{_fmt(q['mean']):>6} {_fmt(q['median']):>6} {_fmt(q['min']):>6} {_fmt(q['q10']):>6} "
            f"{r['wall_time_s']:>7.1f}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from tugswarm.cli import help_description
    parser = argparse.ArgumentParser(prog="tugswarm study", description=help_description(__doc__))
    parser.add_argument("config", help="fleet configuration (TOML) with a [kinematic] section")
    parser.add_argument("--trials", type=int, default=100, help="random starts (default 100)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the starts (default: fleet.seed)")
    parser.add_argument("--laws", default=None, help="comma-separated laws (default: controller.law); known: "
                        + ", ".join(sorted(LAWS)))
    parser.add_argument("--horizon", type=float, default=None, help="override kinematic.horizon_s [s]")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config key, e.g. kinematic.robots=10 (repeatable)")
    parser.add_argument("--check-phi", action="store_true",
                        help="record sum phi every step and report its monotonicity (about 2x slower)")
    parser.add_argument("--json", action="store_true", help="print one JSON object per law")
    args = parser.parse_args(argv)
    try:
        cfg = apply_overrides(load_config(args.config), args.set) if args.set else load_config(args.config)
        laws = [s.strip() for s in (args.laws or cfg.controller.law).split(",") if s.strip()]
        unknown = [name for name in laws if name not in LAWS]
        if unknown:
            raise ConfigError(args.config, "--laws", f"unknown law {unknown[0]!r} (known: {', '.join(sorted(LAWS))})")
        if args.trials < 1:
            raise ConfigError(args.config, "--trials", f"must be >= 1, got {args.trials}")
        rows = run_study(cfg, args.trials, cfg.fleet.seed if args.seed is None else args.seed, laws,
                         horizon_s=args.horizon, check_phi=args.check_phi)
    except ConfigError as err:
        print(f"tugswarm study: {err}", file=sys.stderr)
        return 2
    if args.json:
        for row in rows:
            print(json.dumps(row))
    else:
        print(_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
