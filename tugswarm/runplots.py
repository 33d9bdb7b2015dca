"""``tugswarm plot RUN_DIR``: a run's figures, from its ground truth and config (matplotlib, Agg, PNG).

- ``figures/trajectories.png``: every tug's path around the hull in the barge body frame (start
  circle, end marker, final contact point), the hull and the field's sensing band ``ds``.
- ``figures/phi_q.png``: the sum over the tugs of the field's potential phi (log scale) and the
  max-transfer grasp quality q of the attached tugs (with the central optimum), against sim time.
- ``figures/separation.png``: the smallest tug-tug separation (centre distance minus two
  ``robot_radius``) against sim time, with ``field.dmin`` and zero (contact).

Everything comes from ``sitl/truth.csv`` and ``config.toml``, so the figures of a live launch and
of a lock-step run are made the same way. Exit status: 0, or 2 when the run directory has no
ground truth or no config.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["main", "make_figures", "FIGURES"]

FIGURES = ("trajectories.png", "phi_q.png", "separation.png")
_MAX_ROWS = 600  # phi is evaluated on at most this many truth rows (a 300 s run at 2 Hz)


def _series(config: Any, truth: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    from tugswarm.core.field_batch import potential_batch
    from tugswarm.core.grasp import max_transfer

    rows = np.unique(np.linspace(0, len(truth.t) - 1, min(len(truth.t), _MAX_ROWS)).astype(int))
    body = truth.barge_frame()
    phi = np.full(len(rows), np.nan)
    q = np.zeros(len(rows))
    for n, k in enumerate(rows):
        try:
            phi[n] = float(np.sum(potential_batch(body[k], config.hull, config.field)[0]))
        except ValueError:
            pass
        q[n] = float(max_transfer(np.nan_to_num(truth.attach_points[k]), truth.attached[k]))
    return truth.t[rows], phi, q, rows


def _separation(truth: Any, robot_radius: float) -> np.ndarray:
    n = len(truth.tug_ids)
    if n < 2:
        return np.full(len(truth.t), np.nan)
    iu, ju = np.triu_indices(n, 1)
    out = np.empty(len(truth.t))
    for s in range(0, len(truth.t), 512):
        xy = truth.tug_xy[s : s + 512]
        out[s : s + 512] = np.hypot(xy[:, iu, 0] - xy[:, ju, 0], xy[:, iu, 1] - xy[:, ju, 1]).min(axis=1)
    return out - 2.0 * robot_radius


def _q_optimal(run_dir: Path, cfg: Any, n: int) -> float | None:
    """The central optimum: from summary.json when it is there (it takes seconds for large fleets)."""
    from tugswarm.core.grasp import optimal_grasp
    from tugswarm.fleet.rundir import SUMMARY_NAME, read_json

    path = run_dir / SUMMARY_NAME
    if path.exists():
        summary = read_json(path)
        if summary.get("tugs") == n and "q_optimal" in summary:
            return summary["q_optimal"]
    try:
        return optimal_grasp(cfg.hull, n, cfg.field.dmin).q if n else None
    except ValueError:
        return None


def _start_t(run_dir: Path) -> float | None:
    """The START command's sim time (``launch.json``), None when unknown."""
    from tugswarm.fleet.rundir import LAUNCH_NAME, read_json

    path = run_dir / LAUNCH_NAME
    return read_json(path).get("start_t_s") if path.exists() else None


def make_figures(run_dir: str | Path, config: Any | None = None) -> list[Path]:
    """Write the three figures into ``RUN_DIR/figures``; returns their paths.

    Raises:
        FileNotFoundError: no ``sitl/truth.csv`` (a run without a SITL has no ground truth to plot).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tugswarm.config import load_config
    from tugswarm.fleet.rundir import CONFIG_NAME
    from tugswarm.fleet.truth import read_truth, truth_paths

    run_dir = Path(run_dir)
    cfg = config if config is not None else load_config(run_dir / CONFIG_NAME)
    csv = truth_paths(run_dir)[0]
    if not csv.exists():
        raise FileNotFoundError(f"{csv}: no ground truth (a run with real vehicles has none)")
    truth = read_truth(csv)
    out_dir = run_dir / "figures"
    out_dir.mkdir(exist_ok=True)
    paths = [out_dir / name for name in FIGURES]
    hull = np.asarray(cfg.hull.vertices, dtype=float)
    ring = np.vstack([hull, hull[:1]])
    body = truth.barge_frame()
    title = f"{run_dir.name}"

    fig, ax = plt.subplots(figsize=(7, 6))
    ax.fill(ring[:, 0], ring[:, 1], color="0.85", edgecolor="0.2", label="barge hull")
    for k, tug_id in enumerate(truth.tug_ids):
        (line,) = ax.plot(body[:, k, 0], body[:, k, 1], lw=1.2, label=tug_id if len(truth.tug_ids) <= 10 else None)
        ax.plot(body[0, k, 0], body[0, k, 1], "o", mfc="none", color=line.get_color())
        ax.plot(body[-1, k, 0], body[-1, k, 1], "s", ms=4, color=line.get_color())
        p = truth.attach_points[-1, k]
        if not np.isnan(p[0]):
            ax.plot(p[0], p[1], "x", color="k", ms=6)
    ax.set_aspect("equal")
    ax.set_xlabel("barge x [m]")
    ax.set_ylabel("barge y [m]")
    ax.set_title(f"trajectories in the barge frame ({title})\no start, square end, x contact point", fontsize=9)
    if len(truth.tug_ids) <= 10:
        ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(paths[0], dpi=110)
    plt.close(fig)

    start = _start_t(run_dir)
    t, phi, q, _rows = _series(cfg, truth)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    a1.semilogy(t, np.where(phi > 0, phi, np.nan), lw=1.2)
    a1.set_ylabel("sum phi")
    a1.grid(alpha=0.3, which="both")
    a1.set_title(f"potential and grasp quality ({title})", fontsize=9)
    a2.plot(t, q, lw=1.2, label="q (attached tugs)")
    q_opt = _q_optimal(run_dir, cfg, len(truth.tug_ids))
    if q_opt:
        a2.axhline(q_opt, ls="--", color="0.4", label=f"central optimum {q_opt:.2f}")
    if start is not None:
        for a in (a1, a2):
            a.axvline(start, ls=":", color="0.5")
        a1.text(start, 0.98, " START", transform=a1.get_xaxis_transform(), va="top", fontsize=7, color="0.4")
    a2.set_ylabel("q = sum |r_i| [m]")
    a2.set_xlabel("sim time [s]")
    a2.legend(fontsize=8)
    a2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(paths[1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(truth.t, _separation(truth, cfg.field.robot_radius), lw=1.2, label="closest pair")
    ax.axhline(cfg.field.dmin, ls="--", color="tab:green", label=f"dmin = {cfg.field.dmin:g} m")
    ax.axhline(0.0, ls=":", color="tab:red", label="contact")
    if start is not None:
        ax.axvline(start, ls=":", color="0.5", label="START")
    ax.set_xlabel("sim time [s]")
    ax.set_ylabel("separation [m]")
    ax.set_title(f"tug separation: centre distance - 2 robot_radius ({title})", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(paths[2], dpi=110)
    plt.close(fig)
    return paths


def main(argv: list[str] | None = None) -> int:
    from tugswarm.cli import help_description
    parser = argparse.ArgumentParser(prog="tugswarm plot", description=help_description(__doc__))
    parser.add_argument("run_dir", metavar="RUN_DIR")
    args = parser.parse_args(argv)
    try:
        paths = make_figures(args.run_dir)
    except (FileNotFoundError, ValueError) as err:  # ConfigError is a ValueError
        print(f"tugswarm plot: {err}", file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
