"""numba for every granpiv kernel module: its CPU target without scipy.linalg.

numba loads its CPU target (the lowering registries) at the first compiled or cached kernel a
process calls.  One of those modules, ``numba.np.arraymath``, imports
``scipy.linalg.cython_blas`` at its import only to decide whether ``np.correlate`` and
``np.convolve`` in jitted code may call BLAS.  That import costs 0.25-0.5 s of start-up (most
of it scipy's array-API layer, which walks numpy's lazy submodules), and granpiv's kernels call
neither function.  So every kernel module imports this module first, which imports
``numba.np.arraymath`` with numba's BLAS check answering "no": numba then uses its own
inner-product loop for those two functions.  ``np.dot`` and ``np.linalg`` in jitted code are
unaffected: they import scipy's BLAS when they are compiled.

The check is swapped only under numba's compiler lock (no kernel compiles meanwhile) and put
back at once; nothing changes if ``arraymath`` or scipy's BLAS is already imported (a user's
own numba code, a notebook), and no other library's imports are touched.
"""

from __future__ import annotations

import sys

import numba  # noqa: F401 - numba's configuration first, as any ``import numba`` does
import numba.np.linalg as _linalg
from numba.core.compiler_lock import global_compiler_lock


def _no_blas() -> None:
    raise ImportError("granpiv: numba's arraymath needs no BLAS (granpiv/_numba.py)")


def _import_arraymath() -> None:
    if "numba.np.arraymath" in sys.modules or "scipy.linalg.cython_blas" in sys.modules:
        return
    with global_compiler_lock:
        real = _linalg.ensure_blas
        _linalg.ensure_blas = _no_blas
        try:
            import numba.np.arraymath as arraymath
        finally:
            _linalg.ensure_blas = real
        arraymath.ensure_blas = real


_import_arraymath()
