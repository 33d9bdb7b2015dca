"""SITL ground truth in a run directory: ``RUN_DIR/sitl/truth.csv``, ``incidents.json``, ``final.json``.

Written by whoever holds the simulated world: the SITL process of a live launch
(`tugswarm.fleet.sitl_node`) or the lock-step engine (`tugswarm.fleet.lockstep`), with the same
`TruthRecorder`, so summaries and figures read one format.

``truth.csv`` (one row every ``1 / TRUTH_HZ`` s of sim time, exactly on the physics step grid)::

    t, barge_x_m, barge_y_m, barge_yaw_rad, then per tug (config order) <id>.x_m, <id>.y_m,
    <id>.yaw_rad, <id>.attached (0/1), <id>.attach_x_m, <id>.attach_y_m

World frame ENU [m], yaw CCW from east [rad]; attach points are the bow contact points in the barge
body frame [m], empty while the tug is free. Fixed decimals (1 mm, 1e-5 rad) so two identical runs
give identical files. ``incidents.json``: the world's incidents (``t``, ``kind``, ``tugs`` by id,
``severity``). ``final.json``: the sim time at the end and each emulated autopilot's mode and arming
state then, which is how a test sees that every tug was left in HOLD.

`read_truth` loads the CSV back into arrays. Impure (files) but clock-free.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

__all__ = ["TRUTH_HZ", "TruthRecorder", "Truth", "read_truth", "truth_paths", "read_incidents", "read_final"]

TRUTH_HZ = 10.0
"""Ground-truth rows per second of sim time."""

_PER_TUG = ("x_m", "y_m", "yaw_rad", "attached", "attach_x_m", "attach_y_m")


def truth_paths(run_dir: str | Path) -> tuple[Path, Path, Path]:
    """``(truth.csv, incidents.json, final.json)`` under ``RUN_DIR/sitl``."""
    base = Path(run_dir) / "sitl"
    return base / "truth.csv", base / "incidents.json", base / "final.json"


def _f(value: float, digits: int) -> str:
    text = f"{value:.{digits}f}"
    return "0." + "0" * digits if text == "-0." + "0" * digits else text  # no "-0.0000" noise


class TruthRecorder:
    """Writes a world's ground truth at `TRUTH_HZ` (see the module doc).

    Args:
        run_dir: the run directory.
        tug_ids: the tugs in world order (config order).
        dt: the world's physics step [s].
        flush_every_s: flush the CSV to the OS this often in sim time (a killed SITL keeps its rows).
    """

    def __init__(self, run_dir: str | Path, tug_ids: Sequence[str], dt: float, *, flush_every_s: float = 1.0) -> None:
        self.csv_path, self.incidents_path, self.final_path = truth_paths(run_dir)
        self.csv_path.parent.mkdir(parents=True, exist_ok=True)
        self.tug_ids = list(tug_ids)
        self.every = max(1, round(1.0 / (TRUTH_HZ * dt)))
        self.flush_every = max(1, round(flush_every_s / (self.every * dt)))
        self.rows = 0
        self._next_step = 0
        self._file: TextIO | None = self.csv_path.open("w", newline="", encoding="ascii")
        self._csv = csv.writer(self._file, lineterminator="\n")
        header = ["t", "barge_x_m", "barge_y_m", "barge_yaw_rad"]
        header += [f"{tug}.{col}" for tug in self.tug_ids for col in _PER_TUG]
        self._csv.writerow(header)

    def due(self, step_count: int) -> bool:
        """True when the world at ``step_count`` should be recorded (call `sample` then)."""
        return self._file is not None and step_count >= self._next_step

    def sample(self, world: Any) -> None:
        """Record the world now (`sitl.world.World`: tug_state, barge_state, attach_points)."""
        if self._file is None:
            return
        ts, b, pts = world.tug_state(), world.barge_state(), world.attach_points
        row = [_f(world.t, 3), _f(b.position_m[0], 4), _f(b.position_m[1], 4), _f(b.yaw_rad, 5)]
        for i in range(len(self.tug_ids)):
            free = math.isnan(pts[i, 0])
            row += [_f(ts.position_m[i, 0], 4), _f(ts.position_m[i, 1], 4), _f(ts.yaw_rad[i], 5),
                    "1" if ts.attached[i] else "0",
                    "" if free else _f(pts[i, 0], 4), "" if free else _f(pts[i, 1], 4)]
        self._csv.writerow(row)
        self.rows += 1
        self._next_step = world.step_count - world.step_count % self.every + self.every
        if self.rows % self.flush_every == 0:
            self._file.flush()

    def finish(self, world: Any, autopilots: Sequence[Any] = ()) -> None:
        """Write the last row, ``incidents.json`` and ``final.json``; close (idempotent)."""
        if self._file is None:
            return
        if self.rows == 0 or world.step_count % self.every != 0:
            self.sample(world)
        self._file.close()
        self._file = None
        incidents = [{"t": round(float(inc.t), 6), "kind": inc.kind, "tugs": [self.tug_ids[k] for k in inc.who],
                      "severity": round(float(inc.severity), 6)} for inc in world.incidents]
        self.incidents_path.write_text(json.dumps(incidents, indent=1) + "\n", encoding="utf-8")
        final: dict[str, Any] = {"t": round(float(world.t), 6), "tugs": {}}
        for tug_id, ap in zip(self.tug_ids, autopilots):
            final["tugs"][tug_id] = {"mode": getattr(ap.mode, "name", str(ap.mode)), "armed": bool(ap.armed)}
        self.final_path.write_text(json.dumps(final, indent=1) + "\n", encoding="utf-8")


@dataclass(frozen=True, slots=True, eq=False)
class Truth:
    """``truth.csv`` as arrays (K rows, N tugs)."""

    tug_ids: tuple[str, ...]
    t: np.ndarray
    """(K,) sim time [s]."""
    barge: np.ndarray
    """(K, 3) barge x, y [m], yaw [rad], world frame."""
    tug_xy: np.ndarray
    """(K, N, 2) tug positions, world frame [m]."""
    tug_yaw: np.ndarray
    """(K, N) tug yaw [rad]."""
    attached: np.ndarray
    """(K, N) bool."""
    attach_points: np.ndarray
    """(K, N, 2) bow contact point in the barge frame [m]; NaN while free."""

    def barge_frame(self) -> np.ndarray:
        """(K, N, 2) tug positions in the barge body frame [m]."""
        d = self.tug_xy - self.barge[:, None, :2]
        c, s = np.cos(self.barge[:, 2])[:, None], np.sin(self.barge[:, 2])[:, None]
        return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def read_truth(path: str | Path) -> Truth:
    """Load ``truth.csv`` (a run directory or the file itself).

    Raises:
        ValueError: naming the file when its header is not a truth header or a row is short.
    """
    path = Path(path)
    if path.is_dir():
        path = truth_paths(path)[0]
    with path.open(encoding="ascii") as f:
        rows = list(csv.reader(f))
    if not rows or rows[0][:4] != ["t", "barge_x_m", "barge_y_m", "barge_yaw_rad"] or (len(rows[0]) - 4) % 6:
        raise ValueError(f"{path}: not a ground-truth CSV (header {rows[0][:5] if rows else []})")
    ids = tuple(rows[0][4 + 6 * i].rsplit(".", 1)[0] for i in range((len(rows[0]) - 4) // 6))
    body = [r for r in rows[1:] if r]
    for k, r in enumerate(body):
        if len(r) != len(rows[0]):
            raise ValueError(f"{path}: row {k + 2} has {len(r)} fields, want {len(rows[0])} (a truncated file?)")
    n = len(ids)
    data = np.array([[float(v) if v else np.nan for v in r] for r in body], dtype=float).reshape(len(body), 4 + 6 * n)
    per = data[:, 4:].reshape(len(body), n, 6)
    return Truth(ids, data[:, 0], data[:, 1:4], per[..., 0:2], per[..., 2], per[..., 3] > 0.5, per[..., 4:6])


def read_incidents(run_dir: str | Path) -> list[dict[str, Any]]:
    """``incidents.json`` ([] when absent: a run with no SITL)."""
    path = truth_paths(run_dir)[1]
    return json.loads(path.read_text(encoding="utf-8")) if path.exists() else []


def read_final(run_dir: str | Path) -> dict[str, Any] | None:
    """``final.json`` (None when absent)."""
    path = truth_paths(run_dir)[2]
    return json.loads(path.read_text(encoding="utf-8")) if path.exists() else None
