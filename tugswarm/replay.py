"""``tugswarm replay RUN_DIR [--tug ID] [--set section.key=value ...]``: re-run logged tug cores.

Without ``--set``: for each tug's mission log (``RUN_DIR/tugs/<id>/mission*.mcap``, see
``docs/logs.md``), build a fresh core and codecs from the *logged* config (`tugswarm.loop.build`),
feed them the logged inputs through the same `tugswarm.loop.pump` the daemon ran, and check that
every output (commands as canonical JSON, MAVLink frames, zenoh payloads, log lines) is exactly the
logged one. Prints one verdict per log; the first divergence is reported with its time, the input
that preceded it and both outputs. A damaged or truncated log is replayed as far as it is intact.

With ``--set``: the same inputs, open loop, into a core built from the logged config with those
overrides; the setpoints it would have commanded are compared with the logged ones
(`tugswarm.whatif`): a table on stdout and in ``RUN_DIR/whatif/<overrides>/``, and a figure there.

Exit status: 0 all identical (or a what-if ran), 1 a divergence, 3 a damaged or truncated log
(whatever was intact replayed identically), 2 a usage error (no logs, unknown tug, bad override).
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tugswarm.record.mcaplog import LogHeader
from tugswarm.record.mcapreader import CorruptLogError, MissionLogReader
from tugswarm.record.records import INBOUND_TYPES, CoreError, Inbound, LogRecord, Outbound, ShellOut, describe

__all__ = ["main", "replay_log", "find_logs", "TugReplay", "Divergence", "Group"]

EXIT_OK, EXIT_DIVERGED, EXIT_USAGE, EXIT_CORRUPT = 0, 1, 2, 3


@dataclass(frozen=True, slots=True)
class Group:
    """One logged inbound record and the records logged after it (what it produced)."""

    index: int
    input: Inbound
    logged: tuple[LogRecord, ...]
    complete: bool
    """False for the last group of a truncated log: its outputs may be cut short."""


@dataclass(frozen=True, slots=True)
class Divergence:
    t: float
    input_index: int
    input: Inbound
    events: tuple[Any, ...]
    output_index: int
    logged: LogRecord | None
    replayed: Outbound | None
    note: str = ""

    def report(self) -> str:
        lines = [f"first divergence at t={self.t!r} s, input #{self.input_index}, output #{self.output_index}"]
        if self.note:
            lines.append(f"  {self.note}")
        lines.append(f"  input:    {describe(self.input)}")
        for event in self.events[:4]:
            lines.append(f"    event:  {event!r}"[:300])
        lines.append(f"  logged:   {describe(self.logged) if self.logged is not None else '(nothing)'}"[:600])
        lines.append(f"  replayed: {describe(self.replayed) if self.replayed is not None else '(nothing)'}"[:600])
        return "\n".join(lines)


@dataclass
class TugReplay:
    """The outcome of replaying one mission log."""

    path: Path
    tug_id: str = "?"
    header: LogHeader | None = None
    records: int = 0
    inputs: int = 0
    outputs_compared: int = 0
    t_first: float | None = None
    t_last: float | None = None
    divergence: Divergence | None = None
    corruption: CorruptLogError | None = None
    crash: str | None = None
    """The core raised here in the live run and the replay reproduced it."""
    setup_error: str | None = None
    """The log could not be replayed at all (its config does not load in this version)."""
    notes: list[str] = field(default_factory=list)
    shell_frames: int = 0
    """Frames the shell sent outside the pump (``shell/mavlink/tx``), not compared."""

    @property
    def identical(self) -> bool:
        return self.divergence is None and self.setup_error is None

    def verdict(self) -> str:
        span = "" if self.t_first is None else f", t {self.t_first:.3f}..{self.t_last:.3f} s"
        counts = f"{self.records} records ({self.inputs} inputs, {self.outputs_compared} outputs compared{span})"
        if self.setup_error is not None:
            head = f"{self.tug_id}: NOT REPLAYED: {self.setup_error}"
        elif self.divergence is not None:
            head = f"{self.tug_id}: DIVERGED: {counts}\n{self.divergence.report()}"
        elif self.corruption is not None:
            head = f"{self.tug_id}: identical as far as intact: {counts}\n  log damaged: {self.corruption}"
        else:
            head = f"{self.tug_id}: identical: {counts}"
        extra = [f"  note: {n}" for n in self.notes]
        if self.crash:
            extra.append(f"  the live core raised at the end and the replay reproduced it: {self.crash}")
        return "\n".join([f"{self.path}", "  " + head.replace("\n", "\n  "), *extra])


def _groups(reader: MissionLogReader, result: TugReplay) -> Iterator[Group]:
    current: Inbound | None = None
    logged: list[LogRecord] = []
    index = 0
    records = reader.records()
    while True:
        try:
            record = next(records)
        except StopIteration:
            break
        except CorruptLogError as err:
            result.corruption = err
            if current is not None:
                yield Group(index, current, tuple(logged), complete=False)
            return
        result.records += 1
        if isinstance(record, INBOUND_TYPES):
            if current is not None:
                yield Group(index, current, tuple(logged), complete=True)
                index += 1
            current, logged = record, []  # type: ignore[assignment]
            result.inputs += 1
            result.t_first = record.t if result.t_first is None else result.t_first
            result.t_last = record.t
        elif isinstance(record, ShellOut):
            result.shell_frames += 1  # sent by the shell itself, not by the core: nothing to compare
        elif current is None:
            result.notes.append(f"{describe(record)} logged before any input (ignored)")
        else:
            logged.append(record)
    if current is not None:
        yield Group(index, current, tuple(logged), complete=True)


def _compare(group: Group, step: Any) -> Divergence | None:
    logged = [r for r in group.logged if not isinstance(r, CoreError)]
    replayed = list(step.outputs)
    n = len(logged) if not group.complete else max(len(logged), len(replayed))
    for i in range(n):
        a = logged[i] if i < len(logged) else None
        b = replayed[i] if i < len(replayed) else None
        if a != b:
            return Divergence(group.input.t, group.index, group.input, step.events, i, a, b)
    return None


OnStep = Callable[[Group, Any], None]


def replay_log(path: str | Path, overrides: list[str] | None = None, on_step: OnStep | None = None) -> TugReplay:
    """Replay one mission log (see the module doc). Never raises for a bad log; see the result.

    Args:
        path: the ``.mcap``.
        overrides: ``section.key=value`` changes to the logged config (a what-if: outputs are not
            compared, ``on_step`` sees them).
        on_step: called with each group and the replayed `tugswarm.loop.Step`.

    Raises:
        ConfigError: an override is malformed or rejected by the schema.
    """
    from tugswarm.config import apply_overrides, parse_config
    from tugswarm.loop import build, pump

    result = TugReplay(Path(path))
    try:
        reader = MissionLogReader(path)
    except CorruptLogError as err:
        result.corruption = err
        return result
    result.header, result.tug_id = reader.header, reader.header.tug_id
    result.notes += _version_notes(reader.header)
    try:
        config = parse_config(dict(reader.header.config), str(path))
        core, codecs = build(config, reader.header.tug_id)
    except ValueError as err:  # ConfigError is a ValueError: a log from an incompatible version
        result.setup_error = f"cannot rebuild the core from the logged config: {err}"
        return result
    if overrides:
        config = apply_overrides(config, overrides)
        core, codecs = build(config, reader.header.tug_id)
    groups = _groups(reader, result)
    state: dict[str, Group] = {}

    def inputs() -> Iterator[Inbound]:
        for group in groups:
            state["group"] = group
            yield group.input

    try:
        for step in pump(core, codecs, inputs()):
            group = state["group"]
            if on_step is not None:
                on_step(group, step)
            if overrides:
                continue
            divergence = _compare(group, step)
            if divergence is not None:
                result.divergence = divergence
                break
            result.outputs_compared += len(step.outputs)
    except Exception as exc:  # the core raised: fine only if the live core raised here too
        group = state["group"]
        text = f"{type(exc).__name__}: {exc}"
        logged_errors = [r.error for r in group.logged if isinstance(r, CoreError)]
        if text in logged_errors:
            result.crash = text
        elif not overrides:
            result.divergence = Divergence(group.input.t, group.index, group.input, (), 0,
                                           next(iter(group.logged), None), None, f"the replayed core raised {text}")
        else:
            result.notes.append(f"the what-if core raised at t={group.input.t!r}: {text}")
    for _ in groups:  # the rest of the log: count it and check its integrity
        pass
    return result


def _version_notes(header: LogHeader) -> list[str]:
    """Say so when the code replaying differs from the code that logged (a divergence is then expected)."""
    from tugswarm import __version__
    from tugswarm.record.recorder import code_fingerprint, git_describe

    notes = []
    if header.tugswarm_version != __version__:
        notes.append(f"logged by tugswarm {header.tugswarm_version}, replayed by {__version__}")
    if header.code_fingerprint:
        now = code_fingerprint()
        if now != header.code_fingerprint:
            notes.append(f"the code differs from the code that logged (fingerprint {header.code_fingerprint}, now "
                         f"{now}: core/codec/loop/config sources or library versions): a divergence is expected")
        return notes  # the fingerprint is the stronger check; git describe would only add noise
    now = git_describe()
    if header.git_describe and now and header.git_describe != now:
        notes.append(f"logged at git {header.git_describe}, replaying at git {now}")
    return notes


def find_logs(target: str | Path, tug_ids: list[str] | None = None) -> list[Path]:
    """Mission logs of a run directory (or the one ``.mcap`` given), restarts in order."""
    target = Path(target)
    if target.is_file():
        return [target]

    def order(p: Path) -> tuple[str, int]:
        m = re.fullmatch(r"mission(?:-(\d+))?\.mcap", p.name)
        return (p.parent.name, int(m.group(1) or 0) if m else 1 << 30)

    logs = sorted(target.glob("tugs/*/mission*.mcap"), key=order)
    if tug_ids:
        logs = [p for p in logs if p.parent.name in tug_ids]
    return logs


def _parser() -> argparse.ArgumentParser:
    from tugswarm.cli import help_description
    p = argparse.ArgumentParser(prog="tugswarm replay", description=help_description(__doc__),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run directory (or one mission .mcap)")
    p.add_argument("--tug", action="append", metavar="ID", help="only this tug (repeatable)")
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", dest="overrides",
                   help="what-if: re-run open loop with this config change (repeatable), e.g. field.k=0.3")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logs = find_logs(args.run_dir, args.tug)
    if not logs:
        which = f" for tug(s) {', '.join(args.tug)}" if args.tug else ""
        print(f"tugswarm replay: no mission logs{which} under {args.run_dir} (expected tugs/<id>/mission.mcap)",
              file=sys.stderr)
        return EXIT_USAGE
    if args.overrides:
        from tugswarm.configschema import ConfigError
        from tugswarm.whatif import run_whatif

        try:
            return run_whatif(Path(args.run_dir), logs, args.overrides)
        except ConfigError as err:
            print(f"tugswarm replay: --set: {err}", file=sys.stderr)
            return EXIT_USAGE
    status = EXIT_OK
    for path in logs:
        result = replay_log(path)
        print(result.verdict(), flush=True)
        if not result.identical:
            status = EXIT_DIVERGED
        elif result.corruption is not None and status == EXIT_OK:
            status = EXIT_CORRUPT
    return status


if __name__ == "__main__":
    sys.exit(main())
