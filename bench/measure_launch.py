"""Measure: the demo launched live at X = 1, at X = 5 and in lock-step, several times; compare outcomes.

Each run is ``tugswarm launch`` on the demo config (a copy on free ports, `bench_launch.demo_on_free_ports`)
with ``--runs-dir OUT/<mode>-<k>`` (the run directories are kept). Per run: exit status, wall time,
outcome, attached tugs, time to grasp, failsafes, stale inputs, attach points. Then every pair of runs
is compared (same tugs attached; the largest attach-point distance over tugs attached in both), within a
mode (run-to-run spread) and across modes. ``--compare DIR...`` only compares existing run directories.

Run: ``python bench/measure_launch.py --out /tmp/m --modes 1,5,lockstep --repeats 3`` (a mode ``X:nosync``
launches with ``--no-sync``: the SITL's sync points off). Each live run also prints its SITL pacing record
(``sitl/pacing.json``): speed achieved, sync points, and per tug the position -> setpoint loop delay in
sim time (the daemon's tick stamp, the setpoint's arrival, the autopilot loop that applied it).
Exit 0 when every X=1 / X=5 pair agrees within ``--tolerance-m``, 1 otherwise.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_launch import demo_on_free_ports  # noqa: E402


def run_once(out: Path, mode: str, extra: list[str]) -> Path:
    """One launch of the demo in ``mode`` ("lockstep" or a speed); returns its run directory."""
    out.mkdir(parents=True, exist_ok=True)
    cfg = demo_on_free_ports(out)
    speed, _, variant = mode.partition(":")  # "5:nosync" = --speed 5 --no-sync
    opts = ["--lockstep"] if mode == "lockstep" else ["--speed", speed] + (["--no-sync"] if variant == "nosync" else [])
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "tugswarm.cli", "launch", str(cfg), *opts, "--runs-dir",
                           str(out / "runs"), "--no-status", *extra], cwd=out, capture_output=True, text=True,
                          env={**os.environ, "PYTHONUNBUFFERED": "1"})
    (out / "launch.log").write_text(proc.stdout + proc.stderr)
    (out / "wall.json").write_text(json.dumps({"wall_s": time.monotonic() - t0, "exit": proc.returncode}))
    (run,) = sorted((out / "runs").iterdir())[-1:]
    return run


def describe(run: Path) -> dict:
    s = json.loads((run / "summary.json").read_text())
    wall = json.loads((run.parent.parent / "wall.json").read_text()) if (run.parent.parent / "wall.json").exists() \
        else {"wall_s": s["run"].get("wall_time_s"), "exit": s["run"].get("exit_status")}
    return {"run": run, "summary": s, "wall_s": wall["wall_s"], "exit": wall["exit"]}


def pacing_line(d: dict) -> str:
    """The SITL's pacing record: speed achieved, sync points, and the loop delay per tug (sim ms)."""
    path = d["run"] / "sitl" / "pacing.json"
    if not path.exists():
        return ""
    pc = json.loads(path.read_text())
    parts = [f"    speed {pc.get('sim_per_wall', 0):.2f}x, syncs {pc.get('syncs', 0)} (exact {pc.get('syncs_exact', 0)}, "
             f"timeouts {pc.get('sync_timeouts', 0)}, {pc.get('sync_wall_s', 0):.1f} s), lag waits {pc.get('stalls', 0)}"]
    for tug, r in pc.get("loop_delay", {}).items():
        st, ar = r["stamp_ms"], r["arrival_ms"]
        hist = " ".join(f"{k}:{v}" for k, v in r["applied_hist_ms"].items())
        parts.append(f"    {tug}: {r['setpoints']} setpoints; tick stamp median {st['median']:+.1f} [{st['min']:+.1f}, "
                     f"{st['max']:+.1f}] ms, arrival median {ar['median']:.1f} p90 {ar['p90']:.1f} max {ar['max']:.1f} ms, "
                     f"applied after (ms:count) {hist}")
    return "\n".join(parts)


def line(label: str, d: dict) -> str:
    s = d["summary"]
    pts = " ".join(f"{t}=({p[0]:+.3f},{p[1]:+.3f})" if p else f"{t}=-" for t, p in s["attach_points_m"].items())
    ttg = s["time_to_grasp_s"]
    fs = s["failsafes"]
    fs_total = sum(fs.values()) if isinstance(fs, dict) else fs
    return (f"{label:<12} exit {d['exit']} wall {d['wall_s']:6.1f} s  {s['outcome']:<8} attached "
            f"{sum(bool(v) for v in s['attached'].values())}/{len(s['attached'])} grasp "
            f"{'-' if ttg is None else f'{ttg:.1f}'} s  failsafes {fs_total} stale {s.get('stale')}  {pts}")


def compare(a: dict, b: dict) -> tuple[bool, float | None]:
    """(same tugs attached, largest attach-point distance [m] over tugs attached in both)."""
    sa, sb = a["summary"], b["summary"]
    same = sa["attached"] == sb["attached"]
    dists = [math.hypot(p[0] - q[0], p[1] - q[1]) for t, p in sa["attach_points_m"].items()
             if p is not None and (q := sb["attach_points_m"].get(t)) is not None]
    return same, (max(dists) if dists else None)


def report(groups: dict[str, list[dict]], tolerance_m: float) -> bool:
    for mode, runs in groups.items():
        for k, d in enumerate(runs):
            print(line(f"{mode}#{k + 1}", d))
            if (extra := pacing_line(d)):
                print(extra)
        walls = [d["wall_s"] for d in runs]
        ttgs = [d["summary"]["time_to_grasp_s"] for d in runs if d["summary"]["time_to_grasp_s"] is not None]
        print(f"{mode}: median wall {statistics.median(walls):.1f} s, median time to grasp "
              f"{statistics.median(ttgs) if ttgs else float('nan'):.1f} s ({len(ttgs)}/{len(runs)} grasped)")
    ok = True
    for (ma, ra), (mb, rb) in itertools.combinations_with_replacement(groups.items(), 2):
        pairs = itertools.combinations(ra, 2) if ma == mb else itertools.product(ra, rb)
        worst, all_same, n = 0.0, True, 0
        for a, b in pairs:
            same, d = compare(a, b)
            all_same &= same
            worst = max(worst, d if d is not None else math.inf)
            n += 1
        if n == 0:
            continue
        cross = {ma.partition(":")[0], mb.partition(":")[0]} == {"1", "5"} and ma.partition(":")[2] == mb.partition(":")[2]
        good = all_same and worst <= tolerance_m
        if cross:
            ok &= good
        print(f"{ma:>8} vs {mb:<8} {n} pairs: same tugs attached {all_same}; largest attach-point difference "
              f"{worst * 100:.2f} cm{'  -> ' + ('OK' if good else 'DIFFERENT') if cross else ''}")
    return ok


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="/tmp/measure_launch")
    p.add_argument("--modes", default="1,5,lockstep")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--tolerance-m", type=float, default=0.05)
    p.add_argument("--compare", nargs="*", default=None, metavar="MODE=RUN_DIR",
                   help="only compare existing run directories (MODE=path ...)")
    p.add_argument("--extra", default="", help="more launch options (space-separated)")
    args = p.parse_args()
    print(f"load average at start: {' '.join(f'{x:.1f}' for x in os.getloadavg())} ({os.cpu_count()} CPUs)", flush=True)
    groups: dict[str, list[dict]] = {}
    if args.compare is not None:
        for item in args.compare:
            mode, _, path = item.partition("=")
            groups.setdefault(mode, []).append(describe(Path(path)))
    else:
        modes = args.modes.split(",")
        for k in range(args.repeats):
            for mode in modes:
                run = run_once(Path(args.out) / f"{mode}-{k + 1}", mode, args.extra.split())
                d = describe(run)
                groups.setdefault(mode, []).append(d)
                print(line(f"{mode}#{k + 1}", d) + f"  load {os.getloadavg()[0]:.1f}", flush=True)
    print("----")
    ok = report(groups, args.tolerance_m)
    print(f"load average at end: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
