"""The run directory of a launch: ``runs/<UTC time>-<config name>/`` and the files the launcher owns.

Layout (the whole tree, with who writes what, is in docs/launch.md and docs/logs.md)::

    config.toml        the resolved config every child read (config_to_table -> TOML)
    launch.json        how the run went: mode, speed, start/end sim times, end reason, wall time,
                       exit status, processes and restarts
    statuses.jsonl     every tug status the launcher saw (one JSON object a line)
    summary.json       the outcome (`tugswarm.fleet.summary`)
    sitl/              ground truth (`tugswarm.fleet.truth`)
    tugs/<id>/         mission and telemetry logs (the daemons' MissionRecorder)
    figures/           trajectories.png, phi_q.png, separation.png (`tugswarm.runplots`)

The resolved config is written with ``tomli-w`` (a TOML *writer*; the stdlib only reads TOML) and
read back at once: the run directory's config must load into exactly the config the launch runs,
or the launch refuses to start.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

__all__ = [
    "run_dir_name",
    "create_run_dir",
    "write_config",
    "write_json",
    "read_json",
    "write_statuses",
    "read_statuses",
    "CONFIG_NAME",
    "SUMMARY_NAME",
    "LAUNCH_NAME",
    "STATUSES_NAME",
]

CONFIG_NAME = "config.toml"
SUMMARY_NAME = "summary.json"
LAUNCH_NAME = "launch.json"
STATUSES_NAME = "statuses.jsonl"


def run_dir_name(config_name: str, utc: datetime) -> str:
    """``2026-12-14T19-36-05Z-demo``: sortable, no ``:`` (portable file names)."""
    stamp = utc.astimezone(timezone.utc).strftime("%Y-%m-%dT%H-%M-%SZ")
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in config_name) or "config"
    return f"{stamp}-{safe}"


def create_run_dir(runs_dir: str | Path, config_name: str, utc: datetime) -> Path:
    """Create a fresh run directory under ``runs_dir`` (``-2``, ``-3``... if the second is taken)."""
    base = Path(runs_dir)
    base.mkdir(parents=True, exist_ok=True)
    name = run_dir_name(config_name, utc)
    for n in range(1, 1000):
        path = base / (name if n == 1 else f"{name}-{n}")
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path
    raise FileExistsError(f"{base}: no free run directory name for {name}")


def write_config(run_dir: str | Path, config: Any, header: str = "") -> Path:
    """Write the resolved config as TOML and check that it loads back to the same values.

    Raises:
        ValueError: the written file does not load back into ``config`` (a bug: never start then).
    """
    import tomli_w

    from tugswarm.config import config_to_table, load_config

    path = Path(run_dir) / CONFIG_NAME
    lines = [f"# {line}" for line in header.splitlines()]
    text = ("\n".join(lines) + "\n" if lines else "") + tomli_w.dumps(config_to_table(config))
    path.write_text(text, encoding="utf-8")
    back = load_config(path)
    if config_to_table(back) != config_to_table(config):
        raise ValueError(f"{path}: the resolved config does not read back identically")
    return path


def write_json(path: str | Path, data: Any) -> Path:
    path = Path(path)
    path.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n", encoding="utf-8")
    return path


def read_json(path: str | Path) -> Any:
    return json.loads(Path(path).read_text(encoding="utf-8"))


def write_statuses(run_dir: str | Path, records: Iterable[dict[str, Any]]) -> Path:
    path = Path(run_dir) / STATUSES_NAME
    with path.open("w", encoding="utf-8") as f:
        for r in records:
            f.write(json.dumps(r, sort_keys=True) + "\n")
    return path


def read_statuses(run_dir: str | Path) -> list[dict[str, Any]]:
    """``statuses.jsonl`` ([] when absent); a torn last line (a killed launcher) is skipped."""
    path = Path(run_dir) / STATUSES_NAME
    if not path.exists():
        return []
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out
