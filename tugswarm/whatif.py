"""Open-loop what-if replay: how would the setpoints have differed with other parameters?

``tugswarm replay RUN_DIR --set field.k=0.3`` feeds each tug's *logged* inputs to a core built from
the logged config plus the overrides, and compares, tick by tick, the velocity setpoints and phases
it produces with the logged ones. Open loop: the inputs are what really happened, so the what-if
core sees the boat moving as the *logged* commands moved it; the comparison shows where the
commands would first have differed and by how much, not where the boat would have gone.

Per tug: ticks, setpoints in each run, RMS and max of the commanded-velocity difference
``|v_logged - v_whatif|`` [m/s] and of the commanded-heading difference [deg] over the ticks where
both commanded, and the number of ticks at which the phase differed. The table goes to stdout and
``RUN_DIR/whatif/<overrides>/table.md`` (and ``whatif.json``), the figure (commanded speed and
heading against time, logged vs what-if) to ``setpoints.png`` beside it.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from tugswarm.record.records import CoreOut, TickIn

__all__ = ["SetpointSeries", "WhatIfStats", "collect_series", "compare_series", "run_whatif"]


@dataclass
class SetpointSeries:
    """Per tick of one run: commanded east/north velocity [m/s], heading [rad] and phase (None = none)."""

    t: list[float] = field(default_factory=list)
    vel: list[tuple[float, float] | None] = field(default_factory=list)
    heading: list[float | None] = field(default_factory=list)
    phase: list[str | None] = field(default_factory=list)


def _heading(ve: float, vn: float, yaw: float | None) -> float | None:
    if yaw is not None:
        return yaw
    return math.atan2(ve, vn) if math.hypot(ve, vn) > 0 else None  # what Rover derives without a yaw


class _Run:
    def __init__(self) -> None:
        self.series = SetpointSeries()
        self._phase: str | None = None

    def add(self, t: float, outputs: Any, tick: bool) -> None:
        from tugswarm.core.messages import Phase

        setpoint = None
        for out in outputs:
            if not isinstance(out, CoreOut):
                continue
            cmd = json.loads(out.canonical)
            if cmd.get("_type") == "VelocitySetpoint":
                setpoint = cmd
            elif cmd.get("_type") == "Publish" and isinstance(cmd.get("message"), dict):
                phase = cmd["message"].get("phase")
                if isinstance(phase, int) and phase in Phase._value2member_map_:
                    self._phase = Phase(phase).name
        if not tick:
            return
        s = self.series
        s.t.append(t)
        s.phase.append(self._phase)
        if setpoint is None:
            s.vel.append(None)
            s.heading.append(None)
        else:
            ve, vn = float(setpoint["vel_east_mps"]), float(setpoint["vel_north_mps"])
            s.vel.append((ve, vn))
            s.heading.append(_heading(ve, vn, setpoint.get("yaw_ned_rad")))


def collect_series() -> tuple[Any, SetpointSeries, SetpointSeries]:
    """An ``on_step`` callback for `tugswarm.replay.replay_log` and the (logged, what-if) series it fills."""
    logged, whatif = _Run(), _Run()

    def on_step(group: Any, step: Any) -> None:
        tick = isinstance(group.input, TickIn)
        logged.add(group.input.t, group.logged, tick)
        whatif.add(group.input.t, step.outputs, tick)

    return on_step, logged.series, whatif.series


@dataclass(frozen=True)
class WhatIfStats:
    tug_id: str
    ticks: int
    setpoints_logged: int
    setpoints_whatif: int
    paired: int
    rms_dv_mps: float
    max_dv_mps: float
    rms_dheading_deg: float
    max_dheading_deg: float
    phase_differences: int
    first_phase_difference_t: float | None


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def compare_series(tug_id: str, logged: SetpointSeries, whatif: SetpointSeries) -> WhatIfStats:
    """The per-tug statistics of the module doc (NaN where nothing was paired)."""
    dv: list[float] = []
    dh: list[float] = []
    for a, b in zip(logged.vel, whatif.vel, strict=True):
        if a is not None and b is not None:
            dv.append(math.hypot(a[0] - b[0], a[1] - b[1]))
    for a, b in zip(logged.heading, whatif.heading, strict=True):
        if a is not None and b is not None:
            dh.append(abs(math.degrees(_wrap(a - b))))
    phase_diff = [t for t, a, b in zip(logged.t, logged.phase, whatif.phase, strict=True) if a != b]

    def rms(x: list[float]) -> float:
        return math.sqrt(sum(v * v for v in x) / len(x)) if x else math.nan

    return WhatIfStats(
        tug_id=tug_id, ticks=len(logged.t),
        setpoints_logged=sum(v is not None for v in logged.vel), setpoints_whatif=sum(v is not None for v in whatif.vel),
        paired=len(dv), rms_dv_mps=rms(dv), max_dv_mps=max(dv, default=math.nan),
        rms_dheading_deg=rms(dh), max_dheading_deg=max(dh, default=math.nan),
        phase_differences=len(phase_diff), first_phase_difference_t=phase_diff[0] if phase_diff else None,
    )


def _table(stats: list[WhatIfStats], overrides: list[str]) -> str:
    head = ("| tug | ticks | setpoints logged / what-if | RMS dv [m/s] | max dv [m/s] | RMS dheading [deg] "
            "| max dheading [deg] | ticks with another phase | first at [s] |")
    lines = [f"What-if (open loop) with {' '.join(overrides)}", "", head, "|" + " --- |" * 9]
    for s in stats:
        first = "-" if s.first_phase_difference_t is None else f"{s.first_phase_difference_t:.2f}"
        lines.append(f"| {s.tug_id} | {s.ticks} | {s.setpoints_logged} / {s.setpoints_whatif} | {s.rms_dv_mps:.4f} "
                     f"| {s.max_dv_mps:.4f} | {s.rms_dheading_deg:.2f} | {s.max_dheading_deg:.2f} "
                     f"| {s.phase_differences} | {first} |")
    return "\n".join(lines)


def _figure(path: Path, runs: list[tuple[str, SetpointSeries, SetpointSeries]], overrides: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(runs), 2, figsize=(11, 2.6 * len(runs) + 0.6), squeeze=False, sharex=True)
    for row, (tug_id, logged, whatif) in enumerate(runs):
        for series, style, label in ((logged, "-", "logged"), (whatif, "--", " ".join(overrides))):
            speed = [math.hypot(*v) if v is not None else math.nan for v in series.vel]
            heading = [math.degrees(h) % 360 if h is not None else math.nan for h in series.heading]
            axes[row][0].plot(series.t, speed, style, label=label, lw=1.2)
            axes[row][1].plot(series.t, heading, style, label=label, lw=1.2)
        axes[row][0].set_ylabel(f"{tug_id}\ncommanded speed [m/s]")
        axes[row][1].set_ylabel("commanded heading [deg]")
        axes[row][0].legend(loc="best", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("core time t [s]")
    fig.suptitle(f"Setpoints, logged vs what-if (open loop): {' '.join(overrides)}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _slug(overrides: list[str]) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]+", "_", "__".join(overrides))[:120]


def run_whatif(run_dir: Path, logs: list[Path], overrides: list[str]) -> int:
    """Run the what-if for every log; print and write the table and figure. Returns the exit status.

    Raises:
        ConfigError: an override is malformed or rejected.
    """
    from tugswarm.replay import EXIT_CORRUPT, EXIT_DIVERGED, EXIT_OK, replay_log

    status = EXIT_OK
    runs: list[tuple[str, SetpointSeries, SetpointSeries]] = []
    stats: list[WhatIfStats] = []
    for path in logs:
        on_step, logged, whatif = collect_series()
        result = replay_log(path, overrides, on_step)
        label = result.tug_id if path.name == "mission.mcap" else f"{result.tug_id} ({path.name})"
        for note in result.notes:
            print(f"{path}: note: {note}")
        if result.setup_error is not None:
            print(f"{path}: NOT REPLAYED: {result.setup_error}")
            status = EXIT_DIVERGED
            continue
        if result.corruption is not None:
            print(f"{path}: log damaged, what-if over the intact part only: {result.corruption}")
            status = EXIT_CORRUPT if status == EXIT_OK else status
        runs.append((label, logged, whatif))
        stats.append(compare_series(label, logged, whatif))
    out_dir = (run_dir if run_dir.is_dir() else run_dir.parent) / "whatif" / _slug(overrides)
    out_dir.mkdir(parents=True, exist_ok=True)
    table = _table(stats, overrides)
    print(table)
    (out_dir / "table.md").write_text(table + "\n", encoding="utf-8")
    (out_dir / "whatif.json").write_text(json.dumps({"overrides": overrides, "open_loop": True,
                                                     "tugs": [asdict(s) for s in stats]}, indent=2) + "\n")
    if runs:
        _figure(out_dir / "setpoints.png", runs, overrides)
    print(f"\nwritten: {out_dir / 'table.md'}, {out_dir / 'whatif.json'}, {out_dir / 'setpoints.png'}")
    return status
