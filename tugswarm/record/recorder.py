"""`MissionRecorder`: the sink `tugswarm.loop.pump` tees every record into (mission log + tlog).

A daemon creates one per run and passes it to the pump as ``sink``; the pump calls
`MissionRecorder.input` *before* the core sees an inbound record (so a record that crashes the core
is in the log), `MissionRecorder.outputs` after, and `MissionRecorder.error` if the core raised.
MAVLink bytes in both directions also go to the ``.tlog``.

Impure (files). The run-directory layout it writes into is in ``docs/logs.md``:
``RUN_DIR/tugs/<id>/mission.mcap`` and ``RUN_DIR/tugs/<id>/telemetry.tlog``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import subprocess
from pathlib import Path
from typing import TYPE_CHECKING

from tugswarm.record.mcaplog import LogHeader, MissionLogWriter
from tugswarm.record.records import CoreError, Inbound, MavlinkIn, MavlinkOut, ShellOut
from tugswarm.record.tlog import TlogWriter

if TYPE_CHECKING:
    from tugswarm.loop import Step

__all__ = ["MissionRecorder", "tug_log_paths", "git_describe", "code_fingerprint", "FINGERPRINT_SOURCES"]

FINGERPRINT_SOURCES = ("__init__.py", "config.py", "configschema.py", "loop.py", "core", "codec")
"""What the pump's outputs depend on, relative to the ``tugswarm`` package directory."""
FINGERPRINT_LIBRARIES = ("numpy", "scipy", "filterpy", "shapely", "pymap3d", "pymavlink")
"""Libraries whose version can change the core's floats or the codecs' bytes."""


def git_describe(path: str | Path | None = None) -> str:
    """``git describe --always --dirty --tags`` of the tree holding ``path`` (default: this package).

    For the log header (`LogHeader.git_describe`); "" when git or the repository is not there (an
    installed wheel), so a daemon never fails for want of it.
    """
    where = Path(path) if path is not None else Path(__file__).resolve().parent
    try:
        proc = subprocess.run(["git", "-C", str(where), "describe", "--always", "--dirty", "--tags"],
                              capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return ""
    return proc.stdout.strip() if proc.returncode == 0 else ""


def code_fingerprint(package_dir: str | Path | None = None) -> str:
    """A short hash of the code the pump runs: `FINGERPRINT_SOURCES` and the `FINGERPRINT_LIBRARIES` versions.

    Unlike ``git describe`` it sees uncommitted edits, so replay can tell "the code changed" from
    "the core is nondeterministic".
    """
    root = Path(package_dir) if package_dir is not None else Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    files: list[Path] = []
    for name in FINGERPRINT_SOURCES:
        path = root / name
        files += sorted(path.rglob("*.py")) if path.is_dir() else [path] if path.exists() else []
    for path in files:
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    for lib in FINGERPRINT_LIBRARIES:
        try:
            version = importlib.metadata.version(lib)
        except importlib.metadata.PackageNotFoundError:
            version = "-"
        digest.update(f"{lib}={version}\0".encode())
    return digest.hexdigest()[:16]


def tug_log_paths(run_dir: str | Path, tug_id: str, restart: int = 0) -> tuple[Path, Path]:
    """``(mission.mcap, telemetry.tlog)`` of a tug in a run directory (``mission-<n>`` after restart n)."""
    base = Path(run_dir) / "tugs" / tug_id
    suffix = "" if restart == 0 else f"-{restart}"
    return base / f"mission{suffix}.mcap", base / f"telemetry{suffix}.tlog"


class MissionRecorder:
    """Writes one tug's mission log and telemetry log.

    Args:
        mission_path: the ``.mcap`` to create.
        header: the log header (tug id, resolved config, seed, versions, epoch offset).
        tlog_path: the ``.tlog`` to create, or None for no telemetry log.
        chunk_size, flush_interval_s: see `MissionLogWriter`.
    """

    def __init__(self, mission_path: str | Path, header: LogHeader, tlog_path: str | Path | None = None, *,
                 chunk_size: int = 32 * 1024, flush_interval_s: float = 1.0) -> None:
        Path(mission_path).parent.mkdir(parents=True, exist_ok=True)
        if not header.code_fingerprint:
            header = dataclasses.replace(header, code_fingerprint=code_fingerprint())
        self.log = MissionLogWriter(mission_path, header, chunk_size=chunk_size, flush_interval_s=flush_interval_s)
        self.tlog: TlogWriter | None = None
        if tlog_path is not None:
            Path(tlog_path).parent.mkdir(parents=True, exist_ok=True)
            self.tlog = TlogWriter(tlog_path, epoch_offset_s=header.epoch_offset_s)

    @classmethod
    def in_run_dir(cls, run_dir: str | Path, header: LogHeader, restart: int = 0, **kw: float) -> MissionRecorder:
        """A recorder at the standard place of ``header.tug_id`` in ``run_dir``."""
        mission, tlog = tug_log_paths(run_dir, header.tug_id, restart)
        return cls(mission, header, tlog, **kw)  # type: ignore[arg-type]

    def input(self, record: Inbound) -> None:
        """Record an inbound record before the core handles it."""
        self.log.write(record)
        if self.tlog is not None and isinstance(record, MavlinkIn):
            self.tlog.write_rx(record.t, record.data)

    def outputs(self, step: Step) -> None:
        """Record everything one inbound record produced."""
        for out in step.outputs:
            self.log.write(out)
            if self.tlog is not None and isinstance(out, MavlinkOut):
                self.tlog.write_tx(out.t, out.data)
        self.log.mark(step.input.t)

    def error(self, record: Inbound, exc: BaseException) -> None:
        """Record that the core raised on ``record`` (the shell then stops, house rule 8)."""
        self.log.write(CoreError(record.t, f"{type(exc).__name__}: {exc}"))
        self.flush()

    def shell_tx(self, t: float, data: bytes) -> None:
        """Record MAVLink bytes the shell sends itself, outside the pump (HOLD on SIGTERM, ...).

        They go to the tlog and to the mission log's ``shell/mavlink/tx`` channel, which replay does
        not compare (the core did not produce them). Encode them with a session of your own, not
        with the pump's `TugCodecs`, whose sequence numbers the replay must reproduce.
        """
        self.log.write(ShellOut(t, data))
        if self.tlog is not None:
            self.tlog.write_tx(t, data)
        self.flush()

    def flush(self) -> None:
        self.log.flush()
        if self.tlog is not None:
            self.tlog.flush()

    def close(self) -> None:
        """Finish both files (idempotent); a daemon calls it on every exit path."""
        self.log.close()
        if self.tlog is not None:
            self.tlog.close()

    def __enter__(self) -> MissionRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
