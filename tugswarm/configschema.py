"""Turning TOML tables into frozen dataclasses, with errors that name the file and the key path.

This is the machinery only; the fleet schema is in :mod:`tugswarm.config`. Any frozen dataclass can be
a section: its fields' annotations say what a table may hold. Supported field types: ``bool``,
``int``, ``float``, ``str``, ``Literal[...]``, ``X | None``, nested dataclasses, ``tuple[X, ...]``,
fixed ``tuple[X, Y]`` and ``dict[str, X]`` (a table of free keys, e.g. a law's options, whose keys
the section checks itself) of any of these. Unknown keys are errors (a typo never goes unnoticed), and a
``ValueError`` raised by a dataclass's own validation whose message starts with ``"<field>: "`` is
re-labelled with the full key path.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

__all__ = ["ConfigError", "build_section", "convert", "to_table"]

T = TypeVar("T")

_FIELD_PREFIX = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*): (.*)$", re.DOTALL)


class ConfigError(ValueError):
    """A configuration file is wrong; the message names the file, the key path and the reason."""

    def __init__(self, file: str, key_path: str, reason: str) -> None:
        self.file = file
        self.key_path = key_path
        self.reason = reason
        where = f"{file}: {key_path}" if key_path else file
        super().__init__(f"{where}: {reason}")


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(value: Any, tp: Any, path: str, file: str) -> Any:
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        options = get_args(tp)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _convert(value, option, path, file)
            except ConfigError as err:
                errors.append(err.reason)
        raise ConfigError(file, path, " / ".join(errors))
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ConfigError(file, path, f"must be one of {', '.join(map(repr, allowed))}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, dict):
            raise ConfigError(file, path, f"must be a table, got {type(value).__name__}")
        return build_section(tp, value, path, file)
    if origin is dict:
        key_type, value_type = get_args(tp)
        if not isinstance(value, dict):
            raise ConfigError(file, path, f"must be a table, got {type(value).__name__}")
        if key_type is not str:
            raise ConfigError(file, path, f"unsupported schema type {_type_name(tp)} (a bug in the schema)")
        return {k: _convert(v, value_type, _join(path, k), file) for k, v in value.items()}
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(file, path, f"must be an array, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], _join(path, i), file) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(file, path, f"must have exactly {len(args)} elements, got {len(value)}")
        return tuple(_convert(v, a, _join(path, i), file) for i, (v, a) in enumerate(zip(value, args)))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(file, path, f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(file, path, f"must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(file, path, f"must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(file, path, f"must be finite, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(file, path, f"must be a string, got {value!r}")
        return value
    raise ConfigError(file, path, f"unsupported schema type {_type_name(tp)} (a bug in the schema)")


def convert(value: Any, tp: Any, path: str, file: str = "<config>") -> Any:
    """Check and convert one TOML value to the schema type ``tp`` (the types of the module doc).

    Raises:
        ConfigError: naming ``path`` and ``file`` when the value does not fit.
    """
    return _convert(value, tp, path, file)


def build_section(cls: type[T], table: dict[str, Any], path: str = "", file: str = "<config>") -> T:
    """Build the frozen dataclass ``cls`` from a TOML table.

    Args:
        cls: the section's dataclass.
        table: the parsed TOML table.
        path: the table's key path, for messages (``"tugs[2]"``).
        file: the file name, for messages.

    Returns:
        The validated section.

    Raises:
        ConfigError: an unknown or missing key, a wrong type, or a value the section rejects.
    """
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ConfigError(
            file, _join(path, unknown[0]), f"unknown key (known keys here: {', '.join(sorted(fields)) or 'none'})"
        )
    kwargs: dict[str, Any] = {}
    for name, field in fields.items():
        if name in table:
            kwargs[name] = _convert(table[name], hints[name], _join(path, name), file)
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise ConfigError(file, _join(path, name), "missing required key")
    try:
        return cls(**kwargs)
    except ValueError as err:
        if isinstance(err, ConfigError):
            raise
        message = str(err)
        match = _FIELD_PREFIX.match(message)
        if match and match.group(1) in fields:
            raise ConfigError(file, _join(path, match.group(1)), match.group(2)) from None
        raise ConfigError(file, path, message) from None


def to_table(section: Any) -> Any:
    """The inverse of :func:`build_section`: a dataclass back to TOML-able plain data (for run logs)."""
    if dataclasses.is_dataclass(section) and not isinstance(section, type):
        return {f.name: to_table(getattr(section, f.name)) for f in dataclasses.fields(section) if f.init}
    if isinstance(section, tuple):
        return [to_table(v) for v in section]
    if isinstance(section, dict):
        return {k: to_table(v) for k, v in section.items()}
    return section
