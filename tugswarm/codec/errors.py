"""Codec errors, split by who is at fault (style-anchors §6.8).

- `DecodeError`: the *remote* side sent garbage (wrong version, truncated, NaN, bad enum). The caller
  catches it at the codec boundary, counts it and drops the input; it never stops a loop.
- Asking a codec to encode something illegal is a bug in the caller and raises ``ValueError``
  (the value types already refuse to be constructed invalid, so this is rare).
"""

from __future__ import annotations

__all__ = ["DecodeError"]


class DecodeError(ValueError):
    """Remote bytes that do not decode to a valid value.

    Attributes:
        kind: what was being decoded (``"tug-state"``, ``"mavlink"``, ...).
        reason: a short machine-friendly reason (``"version"``, ``"length"``, ``"nan"``, ``"enum"``...),
            suitable as a counter key.
    """

    def __init__(self, kind: str, reason: str, detail: str = "") -> None:
        self.kind = kind
        self.reason = reason
        super().__init__(f"{kind}: {reason}" + (f" ({detail})" if detail else ""))
