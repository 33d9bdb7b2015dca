"""Benchmark: ``tugswarm launch`` wall time (the default demo, live, real time) and lock-step speed.

1. **Demo, live**: ``tugswarm launch`` on the embedded demo (a temporary copy on free ports, speed 1,
   real processes: SITL, barge bridge, three daemons), ``--demo-runs`` times. Reported: the median
   wall time from start to exit, and against a baseline from the same run: the sim time the launch
   covered (what an ideal launcher with zero start-up and shut-down cost would take at speed 1). The
   ratio is the overhead of process start-up, the wait for WAITING, HOLD and shut-down.
2. **Lock-step speed** for 6, 20 and 50 tugs (``configs/fig1.toml``, ``configs/fig6-boats.toml``,
   ``configs/fleet50.toml``): sim seconds per wall second over ``--windows`` windows of
   ``--window-s`` sim seconds after the START command, median; with mission logs (what ``launch
   --lockstep`` does) and without. Baseline from the same run: the SITL alone (`sitl.sim.Sim` stepped
   unpaced, no cores, no codecs), so the ratio says what the fleet's cores, codecs and logs cost.

3. **Replay speed** (``--replay RUN_DIR``, e.g. a run of step 1): `tugswarm.replay.replay_log` of every
   tug's mission log, median of ``--windows`` repeats: logged sim seconds per wall second and records per
   second; baseline from the same run: `MissionLogReader` reading the same file (no core, no codecs).

Run: ``python bench/bench_launch.py [--demo-runs 3] [--windows 3] [--window-s 2] [--skip-demo] [--replay RUN_DIR]``.
The machine is shared: quote the medians and the load average printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tugswarm.config import load_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FLEETS = {6: "configs/fig1.toml", 20: "configs/fig6-boats.toml", 50: "configs/fleet50.toml"}


def _free_base(kind: int, count: int, stride: int) -> int:
    for _ in range(200):
        with socket.socket(socket.AF_INET, kind) as s:
            s.bind(("127.0.0.1", 0))
            base = int(s.getsockname()[1])
        socks = []
        try:
            for i in range(count):
                t = socket.socket(socket.AF_INET, kind)
                socks.append(t)
                t.bind(("127.0.0.1", base + stride * i))
            if base + stride * count < 65000:
                return base
        except OSError:
            pass
        finally:
            for t in socks:
                t.close()
    raise RuntimeError("no free port block")


def demo_on_free_ports(directory: Path, name: str = "demo.toml") -> Path:
    """configs/demo.toml with its SITL (UDP) and zenoh (TCP) port blocks moved to free ones."""
    text = (ROOT / "configs" / "demo.toml").read_text()
    udp, tcp = _free_base(socket.SOCK_DGRAM, 4, 10), _free_base(socket.SOCK_STREAM, 6, 1)
    text = re.sub(r"\[sitl\][^\[]*", f"[sitl]\nbase_port = {udp}\nport_stride = 10\n\n", text)
    text = re.sub(r"\[zenoh\][^\[]*", f'[zenoh]\ntopology = "peer"\nbase_port = {tcp}\n\n', text)
    path = directory / name
    path.write_text(text)
    return path


def launch_once(directory: Path, speed: float, extra: tuple[str, ...] = ()) -> tuple[float, dict, dict, int]:
    """Run ``tugswarm launch`` on a free-port demo copy: (wall s, summary, launch record, exit status)."""
    cfg = demo_on_free_ports(directory)
    runs = directory / "runs"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "tugswarm.cli", "launch", str(cfg), "--speed", f"{speed:g}",
                           "--runs-dir", str(runs), "--no-status", *extra], cwd=directory, capture_output=True,
                          text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    wall = time.monotonic() - t0
    (run,) = sorted(runs.iterdir())[-1:]
    (directory / "launch.log").write_text(proc.stdout + proc.stderr)
    return (wall, json.loads((run / "summary.json").read_text()), json.loads((run / "launch.json").read_text()),
            proc.returncode)


def bench_demo(runs: int) -> None:
    walls, sims, grasp = [], [], []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as d:
            wall, summary, launch, rc = launch_once(Path(d), 1.0)
        walls.append(wall)
        sims.append(summary["sim_time_s"] or 0.0)
        grasp.append(summary["time_to_grasp_s"])
        print(f"  demo run: exit {rc}, wall {wall:.1f} s, sim {summary['sim_time_s']} s, "
              f"grasp {summary['grasped']} in {summary['time_to_grasp_s']} s, START at {launch['start_t_s']:.1f} s")
    w, s = statistics.median(walls), statistics.median(sims)
    print(f"demo live (speed 1), {runs} runs: median wall {w:.1f} s; baseline (sim time covered) {s:.1f} s; "
          f"ratio {w / s:.2f}; median time to grasp {statistics.median([g for g in grasp if g is not None] or [0]):.1f} s")


def _sitl_speed(cfg, steps: int) -> float:  # noqa: ANN001
    from sitl.sim import Sim

    sim = Sim.from_config(cfg)
    for _ in range(steps // 10):
        sim.step()
    t0, s0 = time.perf_counter(), sim.t
    for _ in range(steps):
        loop = sim.is_loop_step
        sim.step()
        if loop:
            for i in range(len(cfg.tugs) + 1):
                sim.poll(i)
    return (sim.t - s0) / (time.perf_counter() - t0)


def _lockstep_speeds(cfg, windows: int, window_s: float, record: bool) -> list[float]:  # noqa: ANN001
    from tugswarm.core.messages import FleetCommandKind, Phase
    from tugswarm.fleet.lockstep import Lockstep, LockstepOptions

    with tempfile.TemporaryDirectory() as d:
        engine = Lockstep(cfg, d, LockstepOptions(record=record))
        while not engine.monitor.all_in(Phase.WAITING):
            engine.step()
            if engine.t > 30.0:
                raise RuntimeError(f"{cfg.fleet.name}: not every tug WAITING after 30 s")
        engine.command(FleetCommandKind.START)
        speeds = []
        per = round(window_s / engine.dt)
        for _ in range(windows):
            t0, s0 = time.perf_counter(), engine.t
            for _ in range(per):
                engine.step()
            speeds.append((engine.t - s0) / (time.perf_counter() - t0))
        engine.close()
    return speeds


def bench_lockstep(windows: int, window_s: float, sizes: list[int]) -> None:
    print(f"lock-step speed, sim s per wall s (median of {windows} windows of {window_s:g} sim s after START):")
    print(f"  {'tugs':>4}  {'config':<24} {'with logs':>10} {'no logs':>10} {'SITL alone':>11} {'ratio (logs/SITL)':>18}")
    for n in sizes:
        cfg = load_config(ROOT / FLEETS[n])
        with_logs = statistics.median(_lockstep_speeds(cfg, windows, window_s, True))
        without = statistics.median(_lockstep_speeds(cfg, windows, window_s, False))
        sitl = statistics.median(_sitl_speed(cfg, round(window_s / (1.0 / cfg.sitl.physics_hz))) for _ in range(windows))
        print(f"  {n:>4}  {FLEETS[n]:<24} {with_logs:>10.3f} {without:>10.3f} {sitl:>11.2f} {with_logs / sitl:>18.4f}",
              flush=True)


def bench_replay(run_dir: Path, repeats: int) -> None:
    from tugswarm.record import MissionLogReader
    from tugswarm.replay import find_logs, replay_log

    logs = find_logs(run_dir)
    print(f"replay of {run_dir} ({len(logs)} mission logs), median of {repeats}:")
    for log in logs:
        walls, reads = [], []
        result = None
        for _ in range(repeats):
            t0 = time.perf_counter()
            sum(1 for _ in MissionLogReader(log).records())
            reads.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            result = replay_log(log)
            walls.append(time.perf_counter() - t0)
        assert result is not None
        span = (result.t_last or 0.0) - (result.t_first or 0.0)
        w, r = statistics.median(walls), statistics.median(reads)
        print(f"  {result.tug_id}: {'identical' if result.identical else 'DIVERGED'}, {result.records} records over "
              f"{span:.1f} sim s: replay {w:.2f} s wall = {span / w:.1f} sim s per wall s, {result.records / w:.0f} "
              f"records/s; read alone {r:.2f} s (replay / read {w / r:.1f})", flush=True)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--demo-runs", type=int, default=3)
    p.add_argument("--windows", type=int, default=3)
    p.add_argument("--window-s", type=float, default=2.0)
    p.add_argument("--sizes", default="6,20,50", help="lock-step fleet sizes (6, 20, 50)")
    p.add_argument("--skip-demo", action="store_true")
    p.add_argument("--skip-lockstep", action="store_true")
    p.add_argument("--replay", default=None, metavar="RUN_DIR", help="also time tugswarm replay of this run")
    args = p.parse_args()
    print(f"load average at start: {' '.join(f'{x:.1f}' for x in os.getloadavg())} ({os.cpu_count()} CPUs)")
    if not args.skip_demo:
        bench_demo(args.demo_runs)
    if not args.skip_lockstep:
        bench_lockstep(args.windows, args.window_s, [int(x) for x in args.sizes.split(",")])
    if args.replay:
        bench_replay(Path(args.replay), args.windows)
    print(f"load average at end: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
