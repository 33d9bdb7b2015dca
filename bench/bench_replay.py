"""Benchmark: replay speed of a mission log, and what recording costs the live loop.

A log of a few minutes of one tug is generated first: the demo fleet (paper law unless ``--law``)
in the SITL (`sitl.sim.Sim`), the real `TugCore` for tug1 through `tugswarm.loop.pump`, recorded
by `MissionRecorder` (the test harness ``tests/record_support.sitl_mission``). Then, each ``--repeats`` times, medians printed:

- ``read``: `MissionLogReader` over the whole file (CRC checks, JSON/base64 decode), the baseline;
- ``replay``: `tugswarm.replay.replay_log` (read + decode through the codecs + the core + encode +
  exact comparison): records/s and logged seconds per wall second, and its ratio to ``read``;
- ``pump``: the logged inputs through a fresh core (no sink), and ``record``: the same steps
  written by a `MissionRecorder` (mcap + tlog) alone, i.e. what recording adds to a live daemon.

Run: ``python bench/bench_replay.py [--seconds 180] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the SITL mission harness lives with the tests

from record_support import demo_config, sitl_mission  # noqa: E402

from tugswarm.loop import build, pump  # noqa: E402
from tugswarm.record import INBOUND_TYPES, MissionLogReader, MissionRecorder  # noqa: E402
from tugswarm.replay import replay_log  # noqa: E402


def _median_time(fn, repeats: int) -> float:  # noqa: ANN001
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=180.0, help="sim seconds of the generated mission")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--law", default="paper", help="controller.law of the mission (the demo ships 'capture')")
    args = ap.parse_args()

    work = Path(tempfile.mkdtemp(prefix="bench_replay_"))
    # the demo's [controller.law_options] belong to its own law (capture): another law runs on its defaults
    keep = args.law == demo_config().controller.law
    cfg = demo_config(f'controller.law="{args.law}"', *([] if keep else ["controller.law_options={}"]))
    t0 = time.perf_counter()
    sitl_mission(work, cfg, args.seconds, tug_ids=["tug1"], start_at_s=2.0)
    gen_s = time.perf_counter() - t0
    log = work / "tugs" / "tug1" / "mission.mcap"
    reader = MissionLogReader(log)
    records = list(reader.records())
    inputs = [r for r in records if isinstance(r, INBOUND_TYPES)]
    span_s = inputs[-1].t - inputs[0].t
    size = log.stat().st_size
    print(f"mission: {args.seconds:.0f} s sim of tug1 (demo config, {args.law} law), generated in {gen_s:.1f} s wall")
    print(f"log: {size / 1e6:.2f} MB, {len(records)} records ({len(inputs)} inputs), {span_s:.1f} s logged, "
          f"{(work / 'tugs' / 'tug1' / 'telemetry.tlog').stat().st_size / 1e6:.2f} MB tlog")

    check = replay_log(log)
    assert check.identical and check.corruption is None, check.verdict()

    read_s = _median_time(lambda: sum(1 for _ in MissionLogReader(log).records()), args.repeats)
    replay_s = _median_time(lambda: replay_log(log), args.repeats)

    def run_pump() -> None:
        core, codecs = build(cfg, "tug1")
        for _ in pump(core, codecs, inputs):
            pass

    core, codecs = build(cfg, "tug1")
    steps = list(pump(core, codecs, inputs))

    def run_record() -> None:  # the sink alone, on precomputed steps: what recording adds to a live step
        with MissionRecorder.in_run_dir(work / "rerecord", reader.header) as rec:
            for step in steps:
                rec.input(step.input)
                rec.outputs(step)

    # interleaved, so that load from other processes on this shared machine hits every figure alike
    times: dict[str, list[float]] = {"read": [], "replay": [], "pump": [], "record": []}
    jobs = {"read": lambda: sum(1 for _ in MissionLogReader(log).records()), "replay": lambda: replay_log(log),
            "pump": run_pump, "record": run_record}
    for _ in range(args.repeats):
        for name, job in jobs.items():
            t0 = time.perf_counter()
            job()
            times[name].append(time.perf_counter() - t0)
    read_s, replay_s, pump_s, rec_s = (statistics.median(times[k]) for k in ("read", "replay", "pump", "record"))

    n = len(records)
    print(f"\nmedians of {args.repeats} interleaved runs:")
    print(f"  read (baseline)   {read_s:7.3f} s  {n / read_s:10.0f} records/s")
    print(f"  replay            {replay_s:7.3f} s  {n / replay_s:10.0f} records/s  "
          f"{span_s / replay_s:7.1f} logged s per wall s   ratio replay/read {replay_s / read_s:.2f}")
    print(f"  pump (no sink)    {pump_s:7.3f} s  {len(inputs) / pump_s:10.0f} inputs/s  "
          f"{1e6 * pump_s / len(inputs):7.1f} us per input")
    print(f"  record (sink)     {rec_s:7.3f} s  {n / rec_s:10.0f} records/s  "
          f"{1e6 * rec_s / len(inputs):7.1f} us per input = {100 * rec_s / pump_s:.0f} % of the pump's time")
    print(f"  live cost of recording: {rec_s / span_s * 100:.2f} % of one core for this tug "
          f"({len(inputs) / span_s:.0f} inputs/s)")
    print(f"\n(files in {work})")


if __name__ == "__main__":
    main()
