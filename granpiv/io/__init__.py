"""Everything that touches a file format: frames in, results and trajectories out.

``open_frames(path)`` picks the reader by content (magic bytes), then by
suffix; a folder or a glob is an image sequence.  ``write_cine`` /
``CineWriter`` write Phantom .cine files frame by frame.
"""

from granpiv.io.base import FrameSource

__all__ = ["CineReader", "CineWriter", "FrameSource", "describe", "open_frames", "write_cine"]

# Readers import numpy/cv2/numba; keep ``import granpiv.io`` light.
_LAZY = {
    "open_frames": "granpiv.io.open",
    "describe": "granpiv.io.open",
    "CineReader": "granpiv.io.cine",
    "CineWriter": "granpiv.io.cine_writer",
    "write_cine": "granpiv.io.cine_writer",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'granpiv.io' has no attribute {name!r}")
