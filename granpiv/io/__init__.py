"""Everything that touches a file format: frames in, results and trajectories out.

``open_frames(path)`` picks the reader by content (magic bytes), then by
suffix; a folder or a glob is an image sequence.  ``write_cine`` /
``CineWriter`` write Phantom .cine files frame by frame.
"""

from granpiv._lazy import lazy_exports
from granpiv.io.base import FrameSource

# Readers import numpy/cv2/numba; keep ``import granpiv.io`` light.
__all__ = ["CineReader", "CineWriter", "FrameSource", "describe", "open_frames", "write_cine"]
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "open_frames": "granpiv.io.open",
        "describe": "granpiv.io.open",
        "CineReader": "granpiv.io.cine",
        "CineWriter": "granpiv.io.cine_writer",
        "write_cine": "granpiv.io.cine_writer",
    },
)
