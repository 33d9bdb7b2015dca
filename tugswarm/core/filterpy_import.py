"""filterpy's :class:`ExtendedKalmanFilter`, imported without ``scipy.stats``, ``scipy.ndimage`` or ``scipy.linalg``.

``import filterpy`` imports every subpackage, and with them three parts of scipy the tug core never calls:

- ``filterpy.stats`` imports ``scipy.stats`` (and with it ``scipy.sparse``, ``optimize``, ``integrate``,
  ``interpolate``, ...: 39 MB of a tug daemon's resident memory, measured with ``/proc/self/status`` VmRSS after
  each import); every filter module of ``filterpy.kalman`` imports ``logpdf`` from it, for the
  ``log_likelihood`` and ``likelihood`` properties, which the core never reads.
- ``filterpy.discrete_bayes`` imports ``scipy.ndimage`` (5 MB) and is not used at all.
- ``scipy.linalg`` (6 MB after the rest of the core, with scipy's own OpenBLAS and LAPACK): filterpy's modules
  import it, or a few of its functions (``inv``, ``cholesky``, ``qr``, ``pinv``, ``expm``, ``block_diag``),
  at import time and call them only inside their methods: the EKF's ``update`` and ``predict_update`` call
  ``linalg.inv``, which the core never calls (its update is `tugswarm.core.kalman.Track.update`, with
  `kalman_floats.small_inverse`); the UKF's, the smoothers' and ``filterpy.common``'s functions the core
  does not use.

So, before filterpy is first imported, those are registered as modules that import the real ones on first use:
the deferred ``filterpy.stats``'s ``logpdf`` and the deferred ``scipy.linalg``'s six functions forward to the
real ones, and any other attribute of any of them loads the real module and returns its attribute. The
``scipy.linalg`` stand-in is in ``sys.modules`` only while filterpy is imported: any other ``import
scipy.linalg`` in the process gets the real module. Nothing is patched or replaced: the filter class is
filterpy's own, unchanged, and everything filterpy does still works, loading scipy when it is first needed
(tests/core/test_filterpy_import.py).
"""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Callable
from typing import Any

__all__ = ["ExtendedKalmanFilter"]

_FILTERPY_DEFERRED = ("filterpy.stats", "filterpy.discrete_bayes")
_LINALG = "scipy.linalg"
# What filterpy's modules take from scipy.linalg at import (`from scipy.linalg import ...`, filterpy 2.0.0):
# common/discretization (expm, block_diag), common/kinematic (block_diag), kalman/sigma_points, UKF (cholesky),
# kalman/square_root (cholesky, qr, pinv), CubatureKalmanFilter (inv, cholesky), fixed_lag_smoother (inv).
_LINALG_FUNCTIONS = ("inv", "cholesky", "qr", "pinv", "expm", "block_diag")


class _Deferred(types.ModuleType):
    """Stands in for a module until something needs more than what it was given."""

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


def _forward(module: str, name: str) -> Callable[..., Any]:
    def call(*args: Any, **kwargs: Any) -> Any:
        return getattr(_real(module), name)(*args, **kwargs)

    call.__name__ = call.__qualname__ = name
    call.__doc__ = f"``{module}.{name}``, imported on first call (tugswarm.core.filterpy_import)."
    return call


def _deferred(name: str, functions: tuple[str, ...] = ()) -> _Deferred:
    module = _Deferred(name, f"{name}, imported on first use (tugswarm.core.filterpy_import)")
    for function in functions:
        setattr(module, function, _forward(name, function))
    return module


_DEFERRED = {"filterpy.stats": _deferred("filterpy.stats", ("logpdf",)),  # the name every filter imports
             "filterpy.discrete_bayes": _deferred("filterpy.discrete_bayes"),
             _LINALG: _deferred(_LINALG, _LINALG_FUNCTIONS)}

if "filterpy" not in sys.modules:  # (imported already: it imported the real modules)
    _linalg_deferred = _LINALG not in sys.modules
    sys.modules.update({name: _DEFERRED[name] for name in _FILTERPY_DEFERRED})
    if _linalg_deferred:
        sys.modules[_LINALG] = _DEFERRED[_LINALG]
    try:
        import filterpy  # its __init__ imports every subpackage
        import filterpy.kalman  # (already, by filterpy's __init__: named for the reader)
    finally:
        if _linalg_deferred and sys.modules.get(_LINALG) is _DEFERRED[_LINALG]:
            del sys.modules[_LINALG]  # from now on `import scipy.linalg` is the real one, for everyone

    for _name in _FILTERPY_DEFERRED:
        if sys.modules.get(_name) is _DEFERRED[_name]:  # bound as `import filterpy.stats` would bind it
            setattr(filterpy, _name.rsplit(".", 1)[1], _DEFERRED[_name])

from filterpy.kalman import ExtendedKalmanFilter  # noqa: E402  (after the deferral, by design)
