"""Canonical JSON for the core's outputs, so replay can compare commands *exactly*.

Two outputs are equal exactly when their canonical texts are equal. The text is JSON with sorted
keys and no whitespace; every float is written with ``repr`` (the shortest text that reads back to
the same IEEE double, so ``0.1 + 0.2`` and ``0.3`` differ, and ``-0.0`` differs from ``0.0``);
integers, booleans and floats stay distinct types (``1``, ``true`` and ``1.0`` are three different
values). Dataclasses become objects tagged with their class name (``"_type"``); enums their value;
tuples and numpy arrays lists; bytes ``{"_bytes": "<base64>"}``; non-finite floats the strings
``"NaN"``, ``"Infinity"``, ``"-Infinity"`` (strict JSON has no literal for them).

Why not compare the objects with ``==``: Python says ``1 == 1.0 == True`` and ``0.0 == -0.0`` and
``nan != nan``; a replay check that is "exact" must not inherit those.

Pure: no I/O.
"""

from __future__ import annotations

import base64
import dataclasses
import enum
import json
import math
from collections.abc import Mapping
from typing import Any

__all__ = ["to_canonical", "canonical_json", "canonical_dumps"]

TYPE_KEY = "_type"


def _float(x: float) -> float | str:
    if math.isfinite(x):
        return float(x)  # drops numpy float subclasses; repr of a plain float is exact
    if math.isnan(x):
        return "NaN"
    return "Infinity" if x > 0 else "-Infinity"


def to_canonical(value: Any) -> Any:
    """Plain JSON data (dict, list, str, int, float, bool, None) for ``value``.

    Raises:
        TypeError: a value of a type with no canonical form (names the type).
    """
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, enum.Enum):
        return to_canonical(value.value)
    if isinstance(value, bool):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return _float(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out = {TYPE_KEY: type(value).__name__}
        for f in dataclasses.fields(value):
            out[f.name] = to_canonical(getattr(value, f.name))
        return out
    if isinstance(value, Mapping):
        return {str(k): to_canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_canonical(v) for v in value]
    if isinstance(value, (bytes, bytearray, memoryview)):
        return {"_bytes": base64.b64encode(bytes(value)).decode("ascii")}
    tolist = getattr(value, "tolist", None)  # numpy arrays and scalars, without importing numpy
    if callable(tolist):
        return to_canonical(tolist())
    raise TypeError(f"no canonical form for a value of type {type(value).__name__}: {value!r}")


def canonical_dumps(data: Any) -> str:
    """The canonical text of data that is already plain JSON (e.g. read back from a log)."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False, ensure_ascii=False)


def canonical_json(value: Any) -> str:
    """The canonical JSON text of ``value`` (see the module docstring)."""
    return canonical_dumps(to_canonical(value))
