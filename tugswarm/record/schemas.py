"""Channels of a tug's mission log and their JSON schemas (what Foxglove shows for each).

Every channel uses message encoding ``json`` with a ``jsonschema`` schema: the one encoding Foxglove,
the ``mcap`` CLI (``mcap cat --json``) and any script can read without our code. Raw bytes (MAVLink
frames, zenoh payloads) are base64 strings marked ``"contentEncoding": "base64"`` (the convention
Foxglove's own JSON schemas use for byte fields). The ``log`` channel uses Foxglove's well-known
``foxglove.Log`` schema so its Log panel lists the core's text records. Each message also carries
``t``, the core time [s] as an exact float (MCAP's ``log_time`` is the same time in integer
nanoseconds, which is what Foxglove plots against, but it rounds).

Pure data; no I/O.
"""

from __future__ import annotations

import json
from typing import Any

__all__ = ["CHANNELS", "SCHEMAS", "LOG_LEVELS", "schema_bytes"]

_T = {"type": "number", "description": "core time [s]: monotonic or sim seconds, exact float"}
_B64 = {"type": "string", "contentEncoding": "base64"}


def _obj(title: str, description: str, props: dict[str, Any]) -> dict[str, Any]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
        "required": list(props),
    }


SCHEMAS: dict[str, dict[str, Any]] = {
    "tugswarm.MavlinkBytes": _obj(
        "tugswarm.MavlinkBytes",
        "MAVLink bytes exactly as received from / sent to the autopilot (decode with pymavlink)",
        {"t": _T, "data": {**_B64, "description": "raw MAVLink bytes"}},
    ),
    "tugswarm.ZenohSample": _obj(
        "tugswarm.ZenohSample",
        "A zenoh sample: key expression, raw payload (tugswarm.codec.payloads) and sample kind",
        {"t": _T, "key": {"type": "string"}, "data": {**_B64, "description": "raw payload bytes"},
         "kind": {"type": "string", "enum": ["put", "delete"], "description": "delete: a liveliness token vanished"}},
    ),
    "tugswarm.Tick": _obj("tugswarm.Tick", "A clock tick of the tug core", {"t": _T}),
    "tugswarm.CoreOutput": _obj(
        "tugswarm.CoreOutput",
        "One command the tug core returned, canonical JSON (_type = the command's class)",
        {"t": _T, "out": {"type": "object", "properties": {"_type": {"type": "string"}}}},
    ),
    "tugswarm.CoreError": _obj(
        "tugswarm.CoreError", "The core raised on the preceding input", {"t": _T, "error": {"type": "string"}}
    ),
    "foxglove.Log": _obj(
        "foxglove.Log",
        "A text record of the tug core (Foxglove's Log schema, plus the exact time t)",
        {
            "timestamp": {
                "type": "object",
                "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}},
            },
            "level": {"type": "integer", "description": "0 UNKNOWN, 1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL"},
            "message": {"type": "string"},
            "name": {"type": "string", "description": "tug id"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0},
            "t": _T,
        },
    ),
}

CHANNELS: dict[str, str] = {
    "mavlink/rx": "tugswarm.MavlinkBytes",
    "zenoh/rx": "tugswarm.ZenohSample",
    "tick": "tugswarm.Tick",
    "mavlink/tx": "tugswarm.MavlinkBytes",
    "zenoh/tx": "tugswarm.ZenohSample",
    "core/out": "tugswarm.CoreOutput",
    "log": "foxglove.Log",
    "core/error": "tugswarm.CoreError",
    "shell/mavlink/tx": "tugswarm.MavlinkBytes",
}
"""Topic -> schema name, in registration order (channel ids 1..9 in every log)."""

LOG_LEVELS: dict[str, int] = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
"""Our level names -> foxglove.Log level numbers."""


def schema_bytes(name: str) -> bytes:
    """The schema text as stored in the MCAP Schema record."""
    return json.dumps(SCHEMAS[name], sort_keys=True, indent=1).encode()
