"""``summary.json``: the outcome of a run, computed from the run directory's files only.

Inputs: the resolved config, the SITL ground truth (``sitl/truth.csv``, ``incidents.json``,
``final.json``), every tug status the launcher saw (``statuses.jsonl``) and the launch record
(``launch.json``: start sim time, end reason). The live launcher and the lock-step engine write the
same files, so one function summarises both, and ``tugswarm report --recompute`` can redo it.

Keys (units in the names; times are sim seconds):

- ``grasped``: every tug attached when the launch decided to end (``launch.json``'s ``end_t_s``; SITL
  truth; without a SITL, every tug's last status ATTACHED); ``outcome``: ``grasp`` / ``timeout`` /
  ``interrupted`` / ``failed`` (why the launch ended).
- ``start_t_s``, ``grasp_t_s``, ``time_to_grasp_s``: the START command, the first truth row with
  every tug attached (10 Hz rows), and their difference (None without grasp).
- ``attached``, ``attach_t_s``, ``attach_points_m``: per tug, attached at the end (as ``grasped``),
  when it first attached, and its bow contact point in the barge frame then.
- ``min_separation_m`` (+ ``_pair``, ``_t_s``): the closest approach of two tugs over the run,
  centre distance minus two ``field.robot_radius`` (comparable with ``field.dmin``).
- ``collisions``: tug-tug collision incidents; ``incidents``: every kind counted.
- ``q_final``: max-transfer ``sum |r_i|`` of the final contact points (eq. 7), ``q_optimal`` the
  central optimum for this many tugs (`tugswarm.core.grasp.optimal_grasp`), ``q_ratio``.
- ``failsafes``: entries into FAULT seen in the statuses (a tug stopping itself for stale input).
- ``dropped``, ``rejected``, ``stale``: the tugs' own counters, summed (last status of each).
- ``final_modes``, ``all_hold``: each autopilot's mode at the end (HOLD expected on every exit path).
- ``run``: how it ran (mode, speed, wall time, run directory): excluded when comparing two runs.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from tugswarm.fleet import rundir
from tugswarm.fleet.truth import Truth, read_final, read_incidents, read_truth, truth_paths

__all__ = ["summarise", "build_summary", "outcome_line"]


def _r(value: float | None, digits: int = 4) -> float | None:
    return None if value is None or not math.isfinite(value) else round(float(value), digits)


def _min_separation(truth: Truth, robot_radius: float) -> tuple[float | None, list[str] | None, float | None]:
    n = len(truth.tug_ids)
    if n < 2 or not len(truth.t):
        return None, None, None
    iu, ju = np.triu_indices(n, 1)
    best, best_k, best_p = math.inf, 0, 0
    for start in range(0, len(truth.t), 512):  # chunks keep the (rows, pairs) array small at 50 tugs
        xy = truth.tug_xy[start : start + 512]
        d = np.hypot(xy[:, iu, 0] - xy[:, ju, 0], xy[:, iu, 1] - xy[:, ju, 1])
        k, p = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[k, p] < best:
            best, best_k, best_p = float(d[k, p]), start + int(k), int(p)
    pair = [truth.tug_ids[iu[best_p]], truth.tug_ids[ju[best_p]]]
    return best - 2.0 * robot_radius, pair, float(truth.t[best_k])


def _failsafes(statuses: list[dict[str, Any]], ids: list[str]) -> dict[str, int]:
    out = dict.fromkeys(ids, 0)
    last: dict[str, str] = {}
    for s in statuses:
        tug, phase = s.get("tug"), s.get("phase")
        if tug in out and phase == "FAULT" and last.get(tug) != "FAULT":
            out[tug] += 1
        if tug in out:
            last[tug] = phase
    return out


def _counters(statuses: list[dict[str, Any]], ids: list[str]) -> dict[str, dict[str, int]]:
    last: dict[str, dict[str, Any]] = {}
    for s in statuses:
        if s.get("tug") in ids:
            last[s["tug"]] = s
    return {i: {k: int(last[i][k]) if i in last else 0 for k in ("dropped", "rejected", "stale")} for i in ids}


def summarise(config: Any, truth: Truth | None, incidents: list[dict[str, Any]], final: dict[str, Any] | None,
              statuses: list[dict[str, Any]], launch: dict[str, Any]) -> dict[str, Any]:
    """The summary (see the module doc) from loaded inputs. Pure."""
    from tugswarm.core.grasp import max_transfer, optimal_grasp

    ids = [t.id for t in config.tugs]
    start_t = launch.get("start_t_s")
    out: dict[str, Any] = {"config": launch.get("config", ""), "fleet": config.fleet.name, "tugs": len(ids),
                           "outcome": launch.get("reason", "unknown")}
    attached = dict.fromkeys(ids, False)
    attach_t: dict[str, float | None] = dict.fromkeys(ids)
    points: dict[str, list[float] | None] = dict.fromkeys(ids)
    grasp_t = None
    q_final = None
    if truth is not None and len(truth.t):
        after = truth.t >= (start_t if start_t is not None else 0.0) - 1e-9
        end_t = launch.get("end_t_s")
        # the outcome is the state when the launch decided to end (a tug that docks during the final
        # HOLD period does not turn a timeout into a grasp)
        e = int(np.searchsorted(truth.t, end_t + 1e-6) - 1) if end_t is not None else len(truth.t) - 1
        e = min(max(e, 0), len(truth.t) - 1)
        att = truth.attached[: e + 1]
        for k, i in enumerate(ids):
            attached[i] = bool(att[-1, k])
            hits = np.flatnonzero(att[:, k] & after[: e + 1])
            attach_t[i] = _r(float(truth.t[hits[0]]), 3) if hits.size else None
            p = truth.attach_points[e, k]
            points[i] = None if np.isnan(p[0]) or not attached[i] else [_r(p[0]), _r(p[1])]
        full = np.flatnonzero(att.all(axis=1) & after[: e + 1])
        grasp_t = float(truth.t[full[0]]) if full.size and bool(att[-1].all()) else None
        pts = np.nan_to_num(truth.attach_points[e])
        q_final = float(max_transfer(pts, att[-1]))
        sep, pair, sep_t = _min_separation(truth, config.field.robot_radius)
    else:
        last = {s["tug"]: s["phase"] for s in statuses if s.get("tug") in attached}
        attached = {i: last.get(i) == "ATTACHED" for i in ids}
        sep = pair = sep_t = None
    grasped = bool(ids) and all(attached.values())
    out["grasped"] = grasped
    out["start_t_s"] = _r(start_t, 3)
    out["grasp_t_s"] = _r(grasp_t, 3) if grasped else None
    out["time_to_grasp_s"] = _r(grasp_t - start_t, 3) if grasped and grasp_t is not None and start_t is not None else None
    out["attached"] = attached
    out["attach_t_s"] = attach_t
    out["attach_points_m"] = points
    out["min_separation_m"] = _r(sep)
    out["min_separation_pair"] = pair
    out["min_separation_t_s"] = _r(sep_t, 3)
    kinds: dict[str, int] = {}
    for inc in incidents:
        kinds[inc["kind"]] = kinds.get(inc["kind"], 0) + 1
    out["collisions"] = kinds.get("tug_collision", 0)
    out["incidents"] = kinds
    out["q_final"] = _r(q_final)
    try:
        q_opt = optimal_grasp(config.hull, len(ids), config.field.dmin).q if ids else None
    except ValueError:
        q_opt = None
    out["q_optimal"] = _r(q_opt)
    out["q_ratio"] = _r(q_final / q_opt) if q_final is not None and q_opt else None
    fs = _failsafes(statuses, ids)
    out["failsafes"] = sum(fs.values())
    out["failsafes_by_tug"] = fs
    counters = _counters(statuses, ids)
    for key in ("dropped", "rejected", "stale"):
        out[key] = sum(c[key] for c in counters.values())
    out["counters_by_tug"] = counters
    modes = {i: (final or {}).get("tugs", {}).get(i, {}).get("mode") for i in ids}
    out["final_modes"] = modes
    out["all_hold"] = bool(ids) and all(m == "HOLD" for m in modes.values())
    out["sim_time_s"] = _r((final or {}).get("t", launch.get("final_t_s")), 3)
    out["run"] = {k: launch[k] for k in ("mode", "speed", "wall_time_s", "exit_status", "restarts", "pacing", "run_dir")
                  if k in launch}
    return out


def build_summary(run_dir: str | Path, config: Any | None = None) -> dict[str, Any]:
    """`summarise` a run directory (its config is read from ``config.toml`` unless given)."""
    from tugswarm.config import load_config

    run_dir = Path(run_dir)
    cfg = config if config is not None else load_config(run_dir / rundir.CONFIG_NAME)
    truth_csv = truth_paths(run_dir)[0]
    truth = read_truth(truth_csv) if truth_csv.exists() else None
    launch_path = run_dir / rundir.LAUNCH_NAME
    launch = rundir.read_json(launch_path) if launch_path.exists() else {}
    return summarise(cfg, truth, read_incidents(run_dir), read_final(run_dir), rundir.read_statuses(run_dir), launch)


def outcome_line(summary: dict[str, Any]) -> str:
    """One line for the end of a launch."""
    n = summary["tugs"]
    k = sum(summary["attached"].values())
    head = f"GRASP in {summary['time_to_grasp_s']:.1f} s" if summary["grasped"] and summary["time_to_grasp_s"] is not None \
        else summary["outcome"].upper()
    sep = summary["min_separation_m"]
    q = summary["q_final"]
    return (f"{head}: attached {k}/{n}, q={q if q is not None else '-'}"
            f" (optimum {summary['q_optimal']}), min separation {sep if sep is not None else '-'} m,"
            f" collisions {summary['collisions']}, failsafes {summary['failsafes']},"
            f" dropped {summary['dropped']}, rejected {summary['rejected']},"
            f" final modes {'all HOLD' if summary['all_hold'] else summary['final_modes']}")
