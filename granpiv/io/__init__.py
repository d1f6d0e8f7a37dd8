"""Everything that touches a file format: frames in, results and trajectories out.

``open_frames(path)`` picks the reader by content (magic bytes), then by
suffix; a folder or a glob is an image sequence.  ``write_cine`` /
``CineWriter`` write Phantom .cine files frame by frame.  ``ArrayFrames(array, fps=...)``
and ``from_pims(reader)`` make frames in memory or behind a pims reader a source too; every
source supports ``len``, ``src[i]`` and slicing (``src[2:6]`` is a source of 4 frames).
"""

from granpiv._lazy import lazy_exports
from granpiv.io.base import FrameSlice, FrameSource

# Readers import numpy/cv2/numba; keep ``import granpiv.io`` light.
__all__ = [
    "ArrayFrames",
    "CineReader",
    "CineWriter",
    "FrameSlice",
    "FrameSource",
    "describe",
    "from_pims",
    "open_frames",
    "write_cine",
]
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "open_frames": "granpiv.io.open",
        "describe": "granpiv.io.open",
        "CineReader": "granpiv.io.cine",
        "CineWriter": "granpiv.io.cine_writer",
        "write_cine": "granpiv.io.cine_writer",
        "ArrayFrames": "granpiv.io.arrays",
        "from_pims": "granpiv.io.arrays",
    },
)
