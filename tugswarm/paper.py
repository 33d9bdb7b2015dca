"""``tugswarm paper fig6|fig8 [--out DIR]``: the paper's Figs. 6-8 from ``configs/fig6.toml`` / ``fig8.toml``.

Runs the kinematic model once (the config's start draw for ``fleet.seed``), writes ``trajectories.png``
(robots around the hull, as Figs. 6 and 8), ``metrics.png`` (``sum phi`` and the grasp metric against time,
as Fig. 7) and ``summary.json`` (what was measured; keys in :func:`summary`). It reports what it measures:
the scenario is the config's, never adjusted to look like the paper.

This is an imperative shell (files, matplotlib).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from tugswarm.config import ConfigError, FleetConfig, apply_overrides, load_config
from tugswarm.core.geometry import Hull
from tugswarm.core.grasp import optimal_grasp
from tugswarm.core.swarm import SwarmResult, simulate
from tugswarm.study import PHI_RTOL, start_positions, swarm_params

__all__ = ["FIGURES", "main", "run_figure", "summary"]

FIGURES = {"fig6": "fig6.toml", "fig8": "fig8.toml"}


def _config_path(name: str) -> Path:
    """``configs/<fig>.toml`` in the working directory, else in the source tree next to the package."""
    for base in (Path.cwd(), Path(__file__).resolve().parents[1]):
        path = base / "configs" / FIGURES[name]
        if path.exists():
            return path
    return Path("configs") / FIGURES[name]


def _perimeter_arc(hull: Hull, points: np.ndarray) -> np.ndarray:
    """Arc length along the boundary (from vertex 0, CCW) of the closest boundary points of ``points``."""
    proj = hull.closest_boundary_points(points)
    starts = np.concatenate([[0.0], np.cumsum(hull.edge_lengths)[:-1]])
    edge = proj.index  # edge index on an edge, vertex index (= arc start of edge k) on a vertex
    along = np.where(proj.on_edge, ((proj.point - hull.vertices[edge]) * hull.tangents[edge]).sum(axis=1), 0.0)
    return starts[edge] + along


def summary(name: str, cfg: FleetConfig, result: SwarmResult, starts: np.ndarray, q_opt: float) -> dict[str, Any]:
    """The measured quantities of one run (trial 0); ``None`` where a quantity does not exist."""
    hull, fp = cfg.hull, cfg.field
    final = result.final_positions[0]
    attached = result.attached[0]
    phi = result.phi_sum[:, 0]
    rises = np.diff(phi)
    n = len(final)
    d_final = np.hypot(*(final[:, None] - final[None]).transpose(2, 0, 1)) + np.diag(np.full(n, np.inf))
    att_idx = np.flatnonzero(attached)
    free_idx = np.flatnonzero(~attached)
    proj = hull.closest_boundary_points(final)
    vertex_dist = np.hypot(*(final[:, None] - hull.vertices[None]).transpose(2, 0, 1)).min(axis=1)
    arcs = np.sort(_perimeter_arc(hull, final[att_idx])) if len(att_idx) else np.zeros(0)
    gaps = np.diff(np.concatenate([arcs, arcs[:1] + hull.perimeter])) if len(arcs) else np.array([hull.perimeter])
    grasp = result.time_to_grasp_s[0]
    start_sd = hull.distance(starts[0])
    closest_two = np.argsort(start_sd)[:2]
    edges = {str(k): int(np.sum(proj.on_edge[att_idx] & (proj.index[att_idx] == k))) for k in range(len(hull.vertices))}
    return {
        "figure": name,
        "config": cfg.source,
        "law": cfg.controller.law,
        "robots": int(n),
        "attached": int(attached.sum()),
        "converged": bool(attached.all()),
        "time_to_grasp_s": None if not np.isfinite(grasp) else float(grasp),
        "min_pair_distance": float(result.run_min_pair_distance[0]),
        "final_min_spacing": float(d_final.min()),
        "final_min_spacing_attached": float(d_final[np.ix_(att_idx, att_idx)].min()) if len(att_idx) > 1 else None,
        "dmin": fp.dmin,
        # rounding makes a flat sum wobble by ulps: a rise counts above 1e-12 relative to phi
        "phi_monotone": bool(np.all(rises <= PHI_RTOL * np.abs(phi[:-1]))),
        "phi_rising_steps": int(np.sum(rises > PHI_RTOL * np.abs(phi[:-1]))),
        "phi_max_rise_per_step": float(max(rises.max(), 0.0)) if rises.size else 0.0,
        "phi_total_rise": float(rises[rises > PHI_RTOL * np.abs(phi[:-1])].sum()),
        "phi_initial": float(phi[0]),
        "phi_final": float(phi[-1]),
        "phi_at_35s": float(np.interp(35.0, result.t_s, phi)),
        "q_initial": float(result.q[0, 0]),
        "q_final": float(result.q[-1, 0]),
        "q_smooth_initial": float(result.q_smooth[0, 0]),
        "q_smooth_final": float(result.q_smooth[-1, 0]),
        "q_optimum": q_opt,
        "q_ratio": float(result.q[-1, 0] / q_opt),
        "collisions": int(result.collisions[0]),
        "attach_times_s": [None if not np.isfinite(t) else float(t) for t in result.attach_time_s[0]],
        "last_attach_s": float(np.nanmax(result.attach_time_s[0])) if len(att_idx) else None,
        "free_robot_hull_distance_m": [float(hull.distance(final[i])) for i in free_idx],
        "free_robots_projecting_on_a_vertex": int(np.sum(~proj.on_edge[free_idx])),
        "free_robot_vertex_distance_m": [float(vertex_dist[i]) for i in free_idx],
        "free_robot_final_speed_mps": _final_speeds(cfg, result)[free_idx].tolist(),
        "attached_per_edge": edges,
        "largest_free_boundary_stretch_m": float(gaps.max()),
        "closest_two_at_start": [int(i) for i in closest_two],
        "closest_two_final_vertex_distance_m": [float(vertex_dist[i]) for i in closest_two],
        "hull_vertices_m": hull.vertices.tolist(),
        "start_positions_m": starts[0].tolist(),
        "final_positions_m": final.tolist(),
        "dt_s": cfg.kinematic.dt_s,
        "horizon_s": float(result.t_s[-1]),
        "capture_tolerance_m": cfg.controller.capture_tolerance_m,
        "seed": cfg.fleet.seed,
    }


def _final_speeds(cfg: FleetConfig, result: SwarmResult) -> np.ndarray:
    law = cfg.controller.build_law()
    vel = law.velocities(result.final_positions[0], result.attached[0], cfg.hull, cfg.field)
    return np.hypot(vel[:, 0], vel[:, 1])


def _plots(name: str, cfg: FleetConfig, result: SwarmResult, q_opt: float, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hull = cfg.hull
    traj = result.positions[:, 0] if result.positions is not None else None
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.fill(*np.vstack([hull.vertices, hull.vertices[:1]]).T, color="0.75", edgecolor="k", lw=1.2, zorder=1)
    if traj is not None:
        for i in range(traj.shape[1]):
            ax.plot(traj[:, i, 0], traj[:, i, 1], color="0.35", lw=0.7, zorder=2)
    start = traj[0] if traj is not None else result.final_positions[0]
    final, att = result.final_positions[0], result.attached[0]
    ax.plot(start[:, 0], start[:, 1], "o", mfc="none", mec="k", ms=4, label="start", zorder=3)
    ax.plot(final[att, 0], final[att, 1], "o", color="k", ms=4, label="attached", zorder=4)
    if (~att).any():
        ax.plot(final[~att, 0], final[~att, 1], "x", color="tab:red", ms=6, label="not attached", zorder=4)
    lim = cfg.field.workspace_radius
    ax.add_patch(plt.Circle((0, 0), lim, fill=False, ls=":", color="0.5"))
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{name}: {len(final)} robots, {int(att.sum())} attached after {result.t_s[-1]:.0f} s")
    paths = [out / "trajectories.png"]
    fig.savefig(paths[0], dpi=120, bbox_inches="tight")
    plt.close(fig)

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    top.plot(result.t_s, result.phi_sum[:, 0], color="k")
    top.set_ylabel("sum phi_i")
    top.set_title("Navigation function")
    bottom.plot(result.t_s, result.q[:, 0], color="k", label="q, eq. 7 (robots in contact)")
    bottom.plot(result.t_s, result.q_smooth[:, 0], color="0.5", ls="--", label="sum |rbar_i| (all robots)")
    bottom.axhline(q_opt, color="tab:blue", ls=":", label="central optimum")
    bottom.set_ylabel("grasping metric [m]")
    bottom.set_xlabel("Time (sec)")
    bottom.legend(fontsize=8, loc="lower right")
    paths.append(out / "metrics.png")
    fig.savefig(paths[1], dpi=120, bbox_inches="tight")
    plt.close(fig)
    return paths


def run_figure(name: str, cfg: FleetConfig, out: Path, *, horizon_s: float | None = None) -> dict[str, Any]:
    """Simulate one figure's scenario, write the figures and ``summary.json`` into ``out``; return the summary."""
    starts = start_positions(cfg, 1, cfg.fleet.seed)
    sim = swarm_params(cfg, horizon_s=horizon_s, record_every=1, record_positions=True)
    result = simulate(starts, cfg.hull, cfg.field, cfg.controller.build_law(), sim)
    q_opt = optimal_grasp(cfg.hull, starts.shape[1], cfg.field.dmin, cfg.field.robot_radius).q
    out.mkdir(parents=True, exist_ok=True)
    data = summary(name, cfg, result, starts, q_opt)
    data["files"] = [p.name for p in _plots(name, cfg, result, q_opt, out)] + ["summary.json"]
    (out / "summary.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    return data


def main(argv: list[str] | None = None) -> int:
    from tugswarm.cli import help_description
    parser = argparse.ArgumentParser(prog="tugswarm paper", description=help_description(__doc__))
    parser.add_argument("figure", choices=sorted(FIGURES))
    parser.add_argument("--out", default=None, help="output directory (default: runs/paper-<figure>)")
    parser.add_argument("--config", default=None, help="scenario config (default: configs/<figure>.toml)")
    parser.add_argument("--horizon", type=float, default=None, help="override kinematic.horizon_s [s]")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    args = parser.parse_args(argv)
    path = Path(args.config) if args.config else _config_path(args.figure)
    try:
        cfg = load_config(path)
        if args.set:
            cfg = apply_overrides(cfg, args.set)
        out = Path(args.out) if args.out else Path(cfg.run.runs_dir) / f"paper-{args.figure}"
        data = run_figure(args.figure, cfg, out, horizon_s=args.horizon)
    except ConfigError as err:
        print(f"tugswarm paper: {err}", file=sys.stderr)
        return 2
    keys = ("robots", "attached", "converged", "time_to_grasp_s", "min_pair_distance", "final_min_spacing", "dmin",
            "phi_monotone", "phi_initial", "phi_final", "q_initial", "q_final", "q_optimum", "collisions")
    print(json.dumps({k: data[k] for k in keys}))
    print(f"wrote {', '.join(str(out / f) for f in data['files'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
