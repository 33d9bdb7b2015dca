"""filterpy's :class:`ExtendedKalmanFilter`, imported without ``scipy.stats`` (~40 MB resident per process).

``filterpy.stats`` imports ``scipy.stats`` at import time (and with it ``scipy.sparse``, ``optimize``,
``integrate``, ``interpolate``, ...: 39 MB of a tug daemon's resident memory, measured with
``/proc/self/status`` VmRSS after each import), and every filter module of ``filterpy.kalman`` imports
``logpdf`` from it, for the ``log_likelihood`` and ``likelihood`` properties. The core never reads those.
So, before filterpy is first imported, ``filterpy.stats`` is registered as a module that imports the real
one on first use: its ``logpdf`` forwards to the real ``logpdf``, and any other attribute loads the real
module and returns its attribute. The filter class is filterpy's own, unchanged; if anything does use
filterpy.stats, scipy.stats loads then, and it works as before (tests/core/test_filterpy_import.py).
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any

__all__ = ["ExtendedKalmanFilter"]

_NAME = "filterpy.stats"


class _DeferredStats(types.ModuleType):
    """Stands in for ``filterpy.stats`` until something needs more than the name ``logpdf``."""

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):  # the import system probes __path__, __spec__...: not a use
            raise AttributeError(name)
        return getattr(_real_stats(), name)


def _real_stats() -> types.ModuleType:
    """The real ``filterpy.stats``, imported now if it was deferred."""
    module = sys.modules.get(_NAME)
    if isinstance(module, _DeferredStats):
        del sys.modules[_NAME]
        try:
            module = importlib.import_module(_NAME)
        except BaseException:
            sys.modules[_NAME] = _DEFERRED
            raise
    return module if module is not None else importlib.import_module(_NAME)


def _logpdf(*args: Any, **kwargs: Any) -> Any:
    return _real_stats().logpdf(*args, **kwargs)


_DEFERRED = _DeferredStats(_NAME, "filterpy.stats, imported on first use (tugswarm.core.filterpy_import)")
_DEFERRED.logpdf = _logpdf  # type: ignore[attr-defined]

if _NAME not in sys.modules:  # (filterpy imported already: its kalman package imported the real stats)
    sys.modules[_NAME] = _DEFERRED  # before filterpy's __init__, which imports filterpy.kalman
    import filterpy

    if isinstance(sys.modules.get(_NAME), _DeferredStats):
        filterpy.stats = _DEFERRED  # type: ignore[attr-defined]  (as `import filterpy.stats` would bind it)

from filterpy.kalman import ExtendedKalmanFilter  # noqa: E402  (after the deferral, by design)
