"""Mission logs (MCAP) and MAVLink telemetry logs (.tlog) of tug daemons: what replay re-runs.

- `tugswarm.record.records`: the inbound/outbound record types the pump moves and the log stores.
- `tugswarm.record.mcaplog`: `LogHeader`, `MissionLogWriter` (crash-tolerant: small chunks, flushes).
- `tugswarm.record.mcapreader`: `MissionLogReader` (strict: every CRC, length, sequence; damage located).
- `tugswarm.record.tlog`: `TlogWriter` (the QGroundControl/MAVProxy .tlog format).
- `tugswarm.record.recorder`: `MissionRecorder`, the pump sink a daemon uses to write both.
- `tugswarm.record.canonical`: canonical JSON of the core's outputs (exact comparison).

Layout of a run directory and the channel list: ``docs/logs.md``.
"""

from __future__ import annotations

from tugswarm.record.mcaplog import LogHeader, MissionLogWriter
from tugswarm.record.mcapreader import CorruptLogError, MissionLogReader, read_mission_log
from tugswarm.record.records import (
    INBOUND_TYPES,
    CoreError,
    CoreOut,
    Inbound,
    LogOut,
    LogRecord,
    MavlinkIn,
    MavlinkOut,
    Outbound,
    ShellOut,
    TickIn,
    ZenohIn,
    ZenohOut,
)
from tugswarm.record.recorder import MissionRecorder, code_fingerprint, git_describe, tug_log_paths
from tugswarm.record.tlog import TlogWriter, read_tlog

__all__ = [
    "CorruptLogError",
    "LogHeader",
    "MissionLogReader",
    "MissionLogWriter",
    "read_mission_log",
    "INBOUND_TYPES",
    "CoreError",
    "CoreOut",
    "Inbound",
    "LogOut",
    "LogRecord",
    "MavlinkIn",
    "MavlinkOut",
    "Outbound",
    "ShellOut",
    "TickIn",
    "ZenohIn",
    "ZenohOut",
    "MissionRecorder",
    "tug_log_paths",
    "git_describe",
    "code_fingerprint",
    "TlogWriter",
    "read_tlog",
]
