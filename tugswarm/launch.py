"""``tugswarm launch [CONFIG] [--speed X] [--lockstep] [--timeout S] [--runs-dir D] [--no-status] [--no-sync]``.

A whole fleet from one TOML file (default: the embedded demo, ``tugswarm/data/demo.toml``, three
tugs around the paper's Fig. 1 barge). The run directory ``runs/<UTC time>-<config name>/`` gets the
resolved config first; every child reads that file.

Live (the default): start the zenoh router (star topology), the SITL (unless ``[sitl] enabled =
false``: real vehicles), the barge bridge and one daemon per tug (`tugswarm.fleet.plan`), supervise
them (`tugswarm.fleet.supervisor`: prefixed output, restarts per ``[run]``), wait until every tug
reports WAITING, send the fleet START, show a status line about every second
(`tugswarm.fleet.status`), and end on grasp (every tug attached, SITL truth), on timeout (sim time;
``--timeout`` overrides ``run.timeout_s``) or on Ctrl-C / SIGTERM. ``--speed X`` runs the SITL X
times faster than real time; every process follows its published sim clock.

``--lockstep``: the same fleet in one process (`tugswarm.fleet.lockstep`), deterministic for the
config's seed and as fast as the CPU allows; same run directory, replayable logs.

On every exit path: the fleet HOLD command, then each daemon's SIGTERM (its handler commands HOLD
once more and flushes its logs), then the bridge, the SITL and the router; SIGKILL for anything
that ignores SIGTERM; then a check that every planned port binds again. Then ``summary.json`` and
the figures are written and the summary is printed with the run directory.

Exit status: 0 grasp; 1 timeout without grasp (or a failed launch: the SITL died); 2 a bad config,
a port in use or a bad option (nothing started); 130 Ctrl-C; 143 SIGTERM.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from dataclasses import replace
from datetime import datetime, timezone
from importlib import resources
from pathlib import Path
from typing import Any, TextIO

from tugswarm.config import ConfigError, FleetConfig, load_config
from tugswarm.fleet import rundir
from tugswarm.fleet.live import LaunchError

__all__ = ["main", "embedded_demo", "load_launch_config", "exit_status", "finish_run", "LaunchError"]

EXIT_GRASP, EXIT_TIMEOUT, EXIT_USAGE, EXIT_SIGINT, EXIT_SIGTERM = 0, 1, 2, 130, 143


def embedded_demo() -> Path:
    """The demo config shipped inside the package (identical to ``configs/demo.toml``)."""
    return Path(str(resources.files("tugswarm").joinpath("data", "demo.toml")))


def load_launch_config(path: str | None, timeout_s: float | None = None) -> tuple[FleetConfig, str]:
    """The config to launch and its name (the file's stem; ``demo`` for the embedded default).

    Raises:
        ConfigError: naming the file and the key.
    """
    file = Path(path) if path else embedded_demo()
    cfg = load_config(file)
    if timeout_s is not None:
        try:
            cfg = replace(cfg, run=replace(cfg.run, timeout_s=float(timeout_s)))
        except ValueError as err:
            raise ConfigError(str(file), "run.timeout_s (--timeout)", str(err).split(": ", 1)[-1]) from None
    return cfg, file.stem


def exit_status(reason: str, signum: int | None = None) -> int:
    if reason == "grasp":
        return EXIT_GRASP
    if reason == "interrupted":
        return EXIT_SIGTERM if signum == signal.SIGTERM else EXIT_SIGINT
    return EXIT_TIMEOUT


# ---------------------------------------------------------------------------------------- lock-step
def _run_lockstep(cfg: FleetConfig, run_dir: Path, stop: Any, out: TextIO, show_status: bool) -> dict[str, Any]:
    from tugswarm.fleet.lockstep import Lockstep, LockstepOptions
    from tugswarm.record.recorder import git_describe

    wall0 = time.monotonic()
    engine = Lockstep(cfg, run_dir, LockstepOptions(epoch_offset_s=time.time(), git_describe=git_describe()))

    last = [-1.0]

    def status(monitor: Any, t: float) -> None:
        # about once a wall second, but only when the truth moved on (a slow big fleet: no repeats)
        truth_t = monitor.truth.t if monitor.truth is not None else 0.0
        if show_status and truth_t > last[0]:
            last[0] = truth_t
            print(f"[launch] {monitor.line(t)}", file=out, flush=True)

    try:
        outcome = engine.run(stop=lambda: bool(stop), on_status=status, wall=time.monotonic)
        record = {"reason": outcome.reason, "start_t_s": outcome.start_t_s, "end_t_s": outcome.end_t_s,
                  "final_t_s": outcome.final_t_s, "steps": outcome.steps}
    except Exception as err:  # a core raised (a bug): the files are closed; summarise what there is
        import traceback

        print(f"[launch] lock-step run failed: {type(err).__name__}: {err}\n{traceback.format_exc()}", file=out)
        record = {"reason": "failed", "start_t_s": None, "end_t_s": engine.t, "final_t_s": engine.t}
    rundir.write_statuses(run_dir, engine.monitor.statuses)
    return {"mode": "lockstep", "speed": None, **record, "lost_messages": engine.lost,
            "wall_time_s": round(time.monotonic() - wall0, 3)}


# ---------------------------------------------------------------------------------------- live
def _run_live(cfg: FleetConfig, run_dir: Path, config_path: Path, speed: float, stop: Any, out: TextIO,
              show_status: bool, sync: bool = True) -> dict[str, Any]:
    from tugswarm.fleet.live import LiveLaunch

    return LiveLaunch(cfg, run_dir, config_path, speed=speed, stop=stop, out=out, show_status=show_status,
                      sync=sync).run()


# ---------------------------------------------------------------------------------------- after
def finish_run(run_dir: Path, cfg: FleetConfig, launch: dict[str, Any], out: TextIO) -> dict[str, Any]:
    """Write launch.json, summary.json and the figures; print the summary. Returns the summary."""
    from tugswarm.fleet.summary import build_summary
    from tugswarm.report import format_summary

    rundir.write_json(run_dir / rundir.LAUNCH_NAME, launch)
    summary = build_summary(run_dir, cfg)
    rundir.write_json(run_dir / rundir.SUMMARY_NAME, summary)
    try:
        from tugswarm.runplots import make_figures

        make_figures(run_dir, cfg)
    except FileNotFoundError as err:  # no SITL: no ground truth to plot
        print(f"[launch] no figures: {err}", file=out)
    except Exception as err:  # a figure must never cost the summary of a mission
        print(f"[launch] figures failed: {type(err).__name__}: {err}", file=out)
    print(format_summary(summary), file=out)
    print(f"run directory: {run_dir}", file=out, flush=True)
    return summary


def _parser() -> argparse.ArgumentParser:
    from tugswarm.cli import help_description
    p = argparse.ArgumentParser(prog="tugswarm launch", description=help_description(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", nargs="?", default=None, help="fleet TOML (default: the embedded demo)")
    p.add_argument("--speed", type=float, default=1.0, help="sim seconds per wall second (live SITL), default 1")
    p.add_argument("--lockstep", action="store_true", help="everything in one process, deterministic, unpaced")
    p.add_argument("--timeout", type=float, default=None, metavar="S", help="sim seconds before giving up (run.timeout_s)")
    p.add_argument("--runs-dir", default=None, metavar="D", help="where run directories go (run.runs_dir)")
    p.add_argument("--no-status", action="store_true", help="no live status lines")
    p.add_argument("--no-sync", action="store_true",
                   help="no SITL sync points (the position -> setpoint loop delay then grows with --speed)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Command-line entry (see the module doc)."""
    from tugswarm.shell import StopFlag

    args = _parser().parse_args(argv)
    out = sys.stdout
    if not args.lockstep and not 0.0 < args.speed <= 1000.0:
        print(f"tugswarm launch: --speed: must be in (0, 1000], got {args.speed:g}", file=sys.stderr)
        return EXIT_USAGE
    try:
        cfg, name = load_launch_config(args.config, args.timeout)
    except ConfigError as err:
        print(f"tugswarm launch: {err}", file=sys.stderr)
        return EXIT_USAGE
    if args.lockstep and not cfg.sitl.enabled:
        print(f"tugswarm launch: {cfg.source}: sitl.enabled: --lockstep needs the SITL (the world runs in-process)",
              file=sys.stderr)
        return EXIT_USAGE
    run_dir = rundir.create_run_dir(args.runs_dir or cfg.run.runs_dir, name, datetime.now(timezone.utc))
    config_path = rundir.write_config(run_dir, cfg, header=f"resolved from {cfg.source} by tugswarm launch")
    stop = StopFlag()
    stop.install()
    mode = "lock-step" if args.lockstep else f"live, speed {args.speed:g}"
    print(f"[launch] {cfg.fleet.name}: {len(cfg.tugs)} tugs ({mode}), run directory {run_dir}", file=out, flush=True)
    try:
        if args.lockstep:
            launch = _run_lockstep(cfg, run_dir, stop, out, not args.no_status)
        else:
            launch = _run_live(cfg, run_dir, config_path, args.speed, stop, out, not args.no_status, not args.no_sync)
    except LaunchError as err:
        print(f"tugswarm launch: {err}", file=sys.stderr)
        return EXIT_USAGE
    launch.update(config=name, config_file=str(cfg.source), run_dir=str(run_dir),
                  signal=signal.Signals(stop.signum).name if stop.signum else None)
    launch["exit_status"] = exit_status(launch["reason"], stop.signum)
    finish_run(run_dir, cfg, launch, out)
    return int(launch["exit_status"])


if __name__ == "__main__":
    sys.exit(main())
