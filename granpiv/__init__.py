"""granpiv: mass-weighted PIV and analysis of colliding granular clusters.

Heavy dependencies (numba, cv2, matplotlib, h5py) are imported lazily by the
modules that need them, so ``import granpiv`` and ``granpiv --help`` are fast.

For notebooks::

    import granpiv
    src = granpiv.open_frames("video.cine")      # len, indexing, slicing (src[2:6])
    run = granpiv.piv_video(src[0:20], {"scale": {"px_per_cm": 12.5}})   # cm/s

Numba's compiled-kernel cache goes to a per-user folder (``NUMBA_CACHE_DIR``, default
``~/.cache/granpiv/numba`` or ``$XDG_CACHE_HOME/granpiv/numba``), never into the installed
package: a cache written inside ``site-packages/granpiv/`` survives ``pip uninstall`` and
leaves a ``granpiv/`` folder that shadows a later editable install (issue 10).  A value the
user set is kept.
"""

import os as _os
import sys as _sys


def _numba_cache_dir() -> str:
    base = _os.environ.get("XDG_CACHE_HOME") or _os.path.join(_os.path.expanduser("~"), ".cache")
    return _os.path.join(base, "granpiv", "numba")


def _set_numba_cache() -> None:
    if _os.environ.get("NUMBA_CACHE_DIR"):
        return
    path = _numba_cache_dir()
    _os.environ["NUMBA_CACHE_DIR"] = path
    if "numba" in _sys.modules:  # imported before granpiv: its config read the env already
        try:
            from numba.core import config as _config

            _config.CACHE_DIR = path
        except (ImportError, AttributeError):  # pragma: no cover - other numba layout
            pass


_set_numba_cache()

from granpiv._version import __version__  # noqa: E402
from granpiv.errors import GranpivError  # noqa: E402

__all__ = [
    "ArrayFrames",
    "GranpivError",
    "__version__",
    "analyze_video",
    "from_pims",
    "load_config",
    "open_frames",
    "piv_video",
]

_LAZY = {
    "open_frames": "granpiv.io.open",
    "ArrayFrames": "granpiv.io.arrays",
    "from_pims": "granpiv.io.arrays",
    "piv_video": "granpiv.piv.video",
    "analyze_video": "granpiv.pipeline",
    "load_config": "granpiv.pipeline",
}


_SUBMODULES = ("io", "piv", "image", "analysis", "pipeline", "synth", "md", "figures")


def __getattr__(name):
    if name in _SUBMODULES:  # ``granpiv.io.ArrayFrames`` after a bare ``import granpiv``
        import importlib

        return importlib.import_module(f"granpiv.{name}")
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'granpiv' has no attribute {name!r}")
