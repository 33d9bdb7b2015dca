"""``tugswarm report RUN_DIR [--json] [--recompute]``: print a run directory's summary.

Reads ``summary.json``; with ``--recompute`` (or when the file is missing, e.g. the launcher was
killed with SIGKILL) it is computed again from the run directory's files
(`tugswarm.fleet.summary.build_summary`) and written back. ``--json`` prints the JSON itself.
Exit status: 0, or 2 when RUN_DIR is not a run directory.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["main", "format_summary"]


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as a short human-readable block."""
    from tugswarm.fleet.summary import outcome_line

    lines = [outcome_line(summary)]
    run = summary.get("run", {})
    if run:
        lines.append("run: " + ", ".join(f"{k}={v}" for k, v in run.items() if k != "run_dir"))
    lines.append(f"sim time {summary.get('sim_time_s')} s, START at {summary.get('start_t_s')} s")
    width = max((len(i) for i in summary["attached"]), default=4)
    lines.append(f"  {'tug':<{width}}  attached  at [s]    contact point (barge frame) [m]  mode   faults  dropped  rejected")
    for tug_id, att in summary["attached"].items():
        p = summary["attach_points_m"].get(tug_id)
        at = summary["attach_t_s"].get(tug_id)
        c = summary["counters_by_tug"].get(tug_id, {})
        point = f"({p[0]:+.3f}, {p[1]:+.3f})" if p else "-"
        lines.append(f"  {tug_id:<{width}}  {'yes' if att else 'no':<8}  {at if at is not None else '-':<8} "
                     f"{point:<32} {summary['final_modes'].get(tug_id) or '-':<6} "
                     f"{summary['failsafes_by_tug'].get(tug_id, 0):<7} {c.get('dropped', 0):<8} {c.get('rejected', 0)}")
    if summary["incidents"]:
        lines.append("incidents: " + ", ".join(f"{k} {v}" for k, v in summary["incidents"].items()))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from tugswarm.cli import help_description
    parser = argparse.ArgumentParser(prog="tugswarm report", description=help_description(__doc__))
    parser.add_argument("run_dir", metavar="RUN_DIR")
    parser.add_argument("--json", action="store_true", help="print summary.json itself")
    parser.add_argument("--recompute", action="store_true", help="recompute the summary from the run's files")
    args = parser.parse_args(argv)
    from tugswarm.fleet.rundir import CONFIG_NAME, SUMMARY_NAME, read_json, write_json
    from tugswarm.fleet.summary import build_summary

    run_dir = Path(args.run_dir)
    path = run_dir / SUMMARY_NAME
    if not (run_dir / CONFIG_NAME).exists():
        print(f"tugswarm report: {run_dir}: not a run directory (no {CONFIG_NAME})", file=sys.stderr)
        return 2
    try:
        if args.recompute or not path.exists():
            summary = build_summary(run_dir)
            write_json(path, summary)
        else:
            summary = read_json(path)
    except (OSError, ValueError) as err:
        print(f"tugswarm report: {err}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    print(f"run directory: {run_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
