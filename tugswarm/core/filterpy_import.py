"""filterpy's :class:`ExtendedKalmanFilter`, imported without ``scipy.stats`` and ``scipy.ndimage`` (~44 MB).

``import filterpy`` imports every subpackage. ``filterpy.stats`` imports ``scipy.stats`` (and with it
``scipy.sparse``, ``optimize``, ``integrate``, ``interpolate``, ...: 39 MB of a tug daemon's resident memory,
measured with ``/proc/self/status`` VmRSS after each import), and every filter module of ``filterpy.kalman``
imports ``logpdf`` from it, for the ``log_likelihood`` and ``likelihood`` properties, which the core never
reads; ``filterpy.discrete_bayes`` imports ``scipy.ndimage`` (5 MB) and is not used at all. So, before filterpy
is first imported, those two are registered as modules that import the real ones on first use: the deferred
``filterpy.stats``'s ``logpdf`` forwards to the real ``logpdf``, and any other attribute of either loads the
real module and returns its attribute. The filter class is filterpy's own, unchanged; if anything does use
them, scipy loads then, and they work as before (tests/core/test_filterpy_import.py).
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any

__all__ = ["ExtendedKalmanFilter"]

_DEFERRED_NAMES = ("filterpy.stats", "filterpy.discrete_bayes")


class _Deferred(types.ModuleType):
    """Stands in for a filterpy subpackage until something needs more than what it was given."""

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):  # the import system probes __path__, __spec__...: not a use
            raise AttributeError(name)
        return getattr(_real(self.__name__), name)


def _real(name: str) -> types.ModuleType:
    """The real module ``name``, imported now if it was deferred."""
    module = sys.modules.get(name)
    if isinstance(module, _Deferred):
        del sys.modules[name]
        try:
            module = importlib.import_module(name)
        except BaseException:
            sys.modules[name] = _DEFERRED[name]
            raise
    return module if module is not None else importlib.import_module(name)


def _logpdf(*args: Any, **kwargs: Any) -> Any:
    return _real("filterpy.stats").logpdf(*args, **kwargs)


_DEFERRED = {name: _Deferred(name, f"{name}, imported on first use (tugswarm.core.filterpy_import)")
             for name in _DEFERRED_NAMES}
_DEFERRED["filterpy.stats"].logpdf = _logpdf  # type: ignore[attr-defined]  (the name every filter imports)

if "filterpy" not in sys.modules:  # (imported already: it imported the real subpackages)
    sys.modules.update(_DEFERRED)  # before filterpy's __init__, which imports every subpackage
    import filterpy

    for _name, _module in _DEFERRED.items():
        if sys.modules.get(_name) is _module:  # bound as `import filterpy.stats` would bind it
            setattr(filterpy, _name.rsplit(".", 1)[1], _module)

from filterpy.kalman import ExtendedKalmanFilter  # noqa: E402  (after the deferral, by design)
