"""numba's CPU target, loaded once for every granpiv kernel module, without scipy.linalg.

numba loads its CPU target (the lowering registries) at the first compiled or cached kernel a
process calls.  One of those registries, ``numba.np.arraymath``, imports
``scipy.linalg.cython_blas`` only to decide whether ``np.correlate`` and ``np.convolve`` in
jitted code may call BLAS.  That import costs 0.25-0.5 s of start-up (most of it scipy's
array-API layer, which walks numpy's lazy submodules), and granpiv's kernels call neither
function.  So every kernel module imports this module first, which loads the target here with
that one module hidden: numba then uses its own inner-product loop for those two functions.
``np.dot`` and ``np.linalg`` in jitted code are unaffected: they import scipy's BLAS when they
are compiled.

Nothing is hidden if the target is already loaded or scipy's BLAS is already imported (a user's
own numba code, a notebook), so this never changes what another library sees.
"""

from __future__ import annotations

import sys

import numba  # noqa: F401 - imported here so that the target below is numba's own
from numba.core.registry import cpu_target

_BLAS = "scipy.linalg.cython_blas"


def _load_target() -> None:
    if "numba.np.arraymath" in sys.modules or _BLAS in sys.modules:
        return
    sys.modules[_BLAS] = None  # ``import`` raises ImportError, before importing scipy.linalg
    try:
        cpu_target.target_context.refresh()
    finally:
        if sys.modules.get(_BLAS, 0) is None:
            del sys.modules[_BLAS]


_load_target()
