"""One helper for the subpackages' lazy exports (PEP 562 module ``__getattr__``).

A subpackage whose public names live in heavy submodules (numba, cv2, h5py) lists them
once and stays cheap to import::

    from granpiv._lazy import lazy_exports

    __all__ = ["open_frames"]
    __getattr__, __dir__ = lazy_exports(__name__, {"open_frames": "granpiv.io.open"})
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : mapping
        Public name -> the module that defines it (imported on first access).
    """
    exports = dict(exports)

    def __getattr__(name: str) -> object:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(sys.modules[package], name, value)  # the next access is a plain lookup
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(exports))

    return __getattr__, __dir__
